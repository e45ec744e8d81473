/* The characters the server holds in memory: for each, its trained model,
 * posing state and Draco encoders. Loaded at start-up; afterwards only the
 * loop thread changes the list (an upload published, a character deleted),
 * and an entry is never changed once served, except the encoders' scratch:
 * each thread that encodes has its own slot of encoders (slot 0 the event
 * loop's, then one per compute thread), picked through sf_codec_slot. A job
 * that uses an entry off the loop holds it (sf_entry_hold), so a deleted
 * character is freed only when its last job is done. */
#ifndef SF_REGISTRY_H
#define SF_REGISTRY_H

#include <stdatomic.h>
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
    sf_entry_codecs *codecs;   /* [n_codecs]: the registry's n_slots */
    int n_codecs;
    sf_gltf_draco_layout gltf; /* what a Draco decoder makes of this topology */
    sf_basis_cache *basis;     /* basis.glb, built on first use (any thread) */
    int uploaded;              /* stored under --data by POST /v1/characters: deletable */
    /* The registry's hold and each job's (sf_entry_hold): a deleted
     * character lives on until the last job that uses it is done. */
    atomic_int refs;
} sf_entry;

/* Where a character that is not served (yet) stands: a folder that failed
 * to load, or an upload on its way (GET /v1/characters/{id} "status"). */
typedef enum sf_character_state {
    SF_CHARACTER_READY,
    SF_CHARACTER_IMPORTING,      /* its glTF being read */
    SF_CHARACTER_NEEDS_FEATURES, /* read, but no FPs known for its topology */
    SF_CHARACTER_TRAINING,
    SF_CHARACTER_FAILED,
} sf_character_state;

/* "ready", "importing", "needs_features", "training" or "failed". */
const char *sf_character_state_name(sf_character_state s);

typedef struct sf_character_status {
    char id[64];
    atomic_int state;          /* sf_character_state: an upload's job moves it on */
    char message[256];         /* why it failed, or what it needs */
    int uploaded;
    int busy;                  /* a job works on it: not to be deleted or replaced */
} sf_character_status;

typedef struct sf_registry {
    int n;
    sf_entry **entries;        /* sorted by id; each its own allocation (pointer-stable) */
    int n_status;
    sf_character_status **status; /* the characters not served, in the order they came */
    sf_draco_opts draco;
    int n_slots;               /* codec slots per entry (1 after load) */
    double reach_cm;           /* the labeler's stroke reach for every entry; < 0: its default */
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
 * goes to log (may be NULL). A folder that fails is logged and listed as
 * failed; the others load. */
sf_code sf_registry_load(sf_registry *r, const char *characters_dir,
                         const char *models_dir, const sf_draco_opts *draco,
                         FILE *log, sf_error *err);
/* The characters uploaded before (POST /v1/characters) and stored in dir:
 * each <id>.skfm served (uploaded, deletable), each <id>.glb without one
 * listed as needs_features. A file that can't be read is listed as failed.
 * A missing dir is no error. */
sf_code sf_registry_load_uploads(sf_registry *r, const char *dir, FILE *log, sf_error *err);
void sf_registry_free(sf_registry *r);

/* Every entry's stroke reach (the labeler's), and every later one's. */
void sf_registry_set_reach(sf_registry *r, double reach_cm);

/* The entry of id (len bytes, not necessarily NUL-terminated), or NULL. */
const sf_entry *sf_registry_find(const sf_registry *r, const char *id, size_t len);
/* The status of a character not served, or NULL. */
sf_character_status *sf_registry_status(const sf_registry *r, const char *id, size_t len);

/* A served character of model (taken: *m is left empty, also on failure):
 * its poser and encoders for r's slots, one hold (the caller's). Any thread:
 * it reads only r's options. */
sf_entry *sf_entry_new(const sf_registry *r, sf_model *m, int uploaded, sf_error *err);
const sf_entry *sf_entry_hold(const sf_entry *e);
/* Drop a hold; the last frees the entry. */
void sf_entry_release(const sf_entry *e);

/* Serve e (taking the caller's hold) in place of any status of its id; the
 * loop thread only, like every change below. SF_ERR_INVALID if an entry of
 * that id is served already. */
sf_code sf_registry_add(sf_registry *r, sf_entry *e, sf_error *err);
/* Stop serving id (its jobs still finish with it). 1 if it was served. */
int sf_registry_remove(sf_registry *r, const char *id);
/* The status record of id, made if it has none, set to state and message. */
sf_character_status *sf_registry_set_status(sf_registry *r, const char *id,
                                            sf_character_state state, int uploaded,
                                            const char *message);
void sf_registry_drop_status(sf_registry *r, const char *id);

/* Index of a training pose's name in e, or -1. */
int sf_entry_pose_index(const sf_entry *e, const char *name, size_t len);

#endif
