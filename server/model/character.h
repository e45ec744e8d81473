/* A character: the artist's example poses (identical topology) and the
 * feature points (FPs) used for sketching, loaded from a folder holding
 * poses.tsv, features.tsv and the pose meshes. See characters/README.md. */
#ifndef SF_CHARACTER_H
#define SF_CHARACTER_H

#include "sf_error.h"

#define SF_ID_LEN 16
#define SF_NAME_LEN 64

typedef struct sf_feature {
    char id[SF_ID_LEN];     /* MPEG-4 FDP id, e.g. "8.3" */
    char name[SF_NAME_LEN]; /* e.g. "lip_corner_l" */
    int group;              /* index into sf_character.groups */
    int vertex;             /* 0-based mesh vertex */
    int sketchable, boundary;
    int order;              /* position along its group's path */
} sf_feature;

typedef struct sf_feature_group {
    char name[SF_NAME_LEN];
    int first, count;       /* rows first..first+count-1 of the FP table */
    int closed;             /* 1: closed loop (eyes, lips); 0: open chain */
    int sketchable;
} sf_feature_group;

typedef struct sf_character {
    char name[SF_NAME_LEN]; /* the folder's name, e.g. "ict-generic" */
    int n_vertices, n_faces, n_poses, n_features, n_groups;
    double *poses;          /* n_poses × n_vertices × 3, pose 0 = neutral */
    char (*pose_names)[SF_NAME_LEN];
    int *face_start;        /* n_faces+1 offsets into face_vertices */
    int *face_vertices;
    sf_feature *features;
    sf_feature_group *groups;
} sf_character;

/* Load and validate a character folder. On failure nothing is left
 * allocated and err names the file (and line) at fault. */
sf_code sf_character_load(const char *dir, sf_character *c, sf_error *err);

void sf_character_free(sf_character *c);

/* Rows of FP coordinates: out[p][3f + j] = pose p, feature f, axis j
 * (n_poses × 3·n_features, caller frees). */
double *sf_character_feature_matrix(const sf_character *c);

int sf_character_sketchable_count(const sf_character *c);

#endif

/* Deep copy of everything but the pose coordinates (dst->poses = NULL). */
sf_code sf_character_copy_topology(const sf_character *src, sf_character *dst,
                                   sf_error *err);
