/* The characters the server holds in memory: for each, its trained model,
 * posing state and Draco encoder. Built once at start-up and read-only
 * afterwards. */
#ifndef SF_REGISTRY_H
#define SF_REGISTRY_H

#include <stddef.h>
#include <stdio.h>

#include "draco_codec.h"
#include "gltf_export.h"
#include "model.h"
#include "posing.h"

typedef struct sf_entry {
    const char *id;            /* = model.character.name, the folder's name */
    sf_model model;
    sf_poser poser;
    sf_draco_encoder *draco;
    sf_gltf_draco_layout gltf; /* what a Draco decoder makes of this topology */
} sf_entry;

typedef struct sf_registry {
    int n;
    sf_entry *entries;         /* sorted by id */
    sf_draco_opts draco;
} sf_registry;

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

/* Index of a training pose's name in e, or -1. */
int sf_entry_pose_index(const sf_entry *e, const char *name, size_t len);

#endif
