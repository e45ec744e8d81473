/* The characters the server holds in memory: for each, its trained model,
 * posing state and Draco encoders. Built once at start-up and read-only
 * afterwards, except the encoders' scratch: each thread that encodes has its
 * own slot of encoders (slot 0 the event loop's, then one per compute
 * thread), picked through sf_codec_slot. */
#ifndef SF_REGISTRY_H
#define SF_REGISTRY_H

#include <stddef.h>
#include <stdio.h>

#include "basis_cache.h"
#include "draco_codec.h"
#include "gltf_export.h"
#include "model.h"
#include "posing.h"

/* One thread's encoders for one character. */
typedef struct sf_entry_codecs {
    sf_draco_encoder *draco;   /* full mesh (edgebreaker) */
    sf_draco_stream *stream;   /* pose stream frames (positions only) */
} sf_entry_codecs;

typedef struct sf_entry {
    const char *id;            /* = model.character.name, the folder's name */
    sf_model model;
    sf_poser poser;            /* read-only while posing: shared by all threads */
    sf_draco_encoder *draco;   /* = codecs[0].draco, the event loop's */
    sf_entry_codecs *codecs;   /* [registry's n_slots] */
    sf_gltf_draco_layout gltf; /* what a Draco decoder makes of this topology */
    sf_basis_cache *basis;     /* basis.glb, built on first use (any thread) */
} sf_entry;

/* A character folder that could not be loaded: not served, and said why. */
typedef struct sf_failed_character {
    char id[64];
    char message[256];
} sf_failed_character;

typedef struct sf_registry {
    int n;
    sf_entry *entries;         /* sorted by id */
    int n_failed;
    sf_failed_character *failed; /* the folders skipped, with why */
    sf_draco_opts draco;
    int n_slots;               /* codec slots per entry (1 after load) */
} sf_registry;

/* This thread's codec slot: 0 (the default) for the event loop; a compute
 * thread sets its own before it encodes. */
extern _Thread_local int sf_codec_slot;
/* The compute pool's and the peer loops' thread-start callback: this
 * thread encodes with slot's codecs. */
void sf_codec_slot_set(int slot);

/* This thread's encoders for e. */
sf_entry_codecs *sf_entry_codecs_here(const sf_entry *e);

/* Give every entry n_slots codec slots (n_slots ≥ the current count), before
 * any thread other than the loop uses the registry. */
sf_code sf_registry_set_slots(sf_registry *r, int n_slots, sf_error *err);

/* Every character folder in characters_dir (one holding features.tsv).
 * With models_dir, a cached model file <models_dir>/<id>.skfm is loaded when
 * valid, else the character is trained and the file (re)written. Progress
 * goes to log (may be NULL). */
sf_code sf_registry_load(sf_registry *r, const char *characters_dir,
                         const char *models_dir, const sf_draco_opts *draco,
                         FILE *log, sf_error *err);
void sf_registry_free(sf_registry *r);

/* The entry of id (len bytes, not necessarily NUL-terminated), or NULL. */
const sf_entry *sf_registry_find(const sf_registry *r, const char *id, size_t len);
/* The failed folder of that id, or NULL. */
const sf_failed_character *sf_registry_failed(const sf_registry *r, const char *id, size_t len);

/* Index of a training pose's name in e, or -1. */
int sf_entry_pose_index(const sf_entry *e, const char *name, size_t len);

#endif
