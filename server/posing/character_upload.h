/* An uploaded character's way from a glTF binary to a served entry
 * (POST /v1/characters), run off the event loop: read the file
 * (gltf_import.h), take the FPs of a served character of the same topology
 * or a features.tsv given for it, train, store the model file under the
 * uploads folder (written whole, then renamed: a crash leaves the old state
 * or the new), and build the entry. The loop publishes it (registry.h). */
#ifndef SF_CHARACTER_UPLOAD_H
#define SF_CHARACTER_UPLOAD_H

#include <stddef.h>

#include "registry.h"

typedef struct sf_upload {
    char id[SF_NAME_LEN];
    char dir[2048];             /* the uploads folder: <id>.glb, <id>.features.tsv, <id>.skfm */
    unsigned char *glb;         /* the file (owned); NULL: read <dir>/<id>.glb */
    size_t glb_len;
    int has_features;           /* <dir>/<id>.features.tsv gives the FPs */
    const sf_entry **known;     /* served characters (held) whose FPs may transfer */
    int n_known;
    const sf_registry *registry; /* its options (slots, Draco, reach) only */
    sf_character_status *status; /* moved from importing to training as it goes */
    /* the result */
    sf_character_state outcome; /* READY (entry set), NEEDS_FEATURES or FAILED (err) */
    sf_entry *entry;            /* one hold, the caller's */
    sf_error err;
    double seconds;             /* import + train + store + build */
    char fps_from[SF_NAME_LEN]; /* the served character the FPs came from, if any */
} sf_upload;

/* Any thread: only u's own data and the held entries. */
void sf_upload_run(sf_upload *u);

/* Its buffers and holds (not u itself); a READY entry not taken
 * (u->entry NULL'd by the caller) is released. */
void sf_upload_clear(sf_upload *u);

/* Whether id can name an uploaded character: 1-63 of A-Z a-z 0-9 . _ -,
 * not starting with '.' (it becomes a file name). */
int sf_upload_id_valid(const char *id);

/* Remove id's stored files from dir (its model, glTF and features). */
void sf_upload_remove_files(const char *dir, const char *id);

#endif
