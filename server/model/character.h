/* A character: the artist's example poses (identical topology) and the
 * feature points (FPs) used for sketching, loaded from a folder holding
 * poses.tsv, features.tsv, the pose meshes and, optionally, contours.tsv
 * (the feature curves an artist traces). See characters/README.md. */
#ifndef SF_CHARACTER_H
#define SF_CHARACTER_H

#include <stddef.h>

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
    /* The feature curve an artist traces (contours.tsv): contour_n mesh
     * vertices running through the group's FP vertices in row order, from
     * the first FP's; a closed group's last vertex joins the first. NULL and
     * 0 where there is none (no contours.tsv, no row for the group, or not
     * sketchable): strokes then follow the FP polyline. */
    int *contour;
    int contour_n;
} sf_feature_group;

typedef struct sf_character {
    char name[SF_NAME_LEN]; /* the folder's name, e.g. "ict-generic" */
    int n_vertices, n_faces, n_poses, n_features, n_groups;
    double *poses;          /* n_poses × n_vertices × 3, pose 0 = neutral */
    char (*pose_names)[SF_NAME_LEN];
    int *face_start;        /* n_faces+1 offsets into face_vertices */
    int *face_vertices;
    float *uvs;             /* n_vertices × 2 texture coordinates as glTF's TEXCOORD_0
                               (u right, v down), carried to the exports; NULL: none */
    double *target_range;   /* n_poses × 2: the range of each example pose's weight
                               on the artist's rig (its morph target; glTF
                               mesh.extras.targetRanges), pose 0's unused; NULL:
                               [0, 1] each */
    sf_feature *features;
    sf_feature_group *groups;
} sf_character;

/* Load and validate a character folder. On failure nothing is left
 * allocated and err names the file (and line) at fault. */
sf_code sf_character_load(const char *dir, sf_character *c, sf_error *err);

void sf_character_free(sf_character *c);

/* The FPs (a features.tsv) and, where contours_path is not NULL and the file
 * exists, the contours of a character whose meshes were read another way (a
 * glTF import: name, poses, pose names and faces set), checked as the folder
 * loader checks them. On failure c keeps what it had; free it as ever. */
sf_code sf_character_add_features(sf_character *c, const char *features_path,
                                  const char *contours_path, sf_error *err);

/* Drop c's FPs, groups and contours (c keeps its meshes). */
void sf_character_clear_features(sf_character *c);

/* Area-weighted unit normals at each vertex of c's faces (polygons fanned
 * from their first vertex) with vertices at positions (n_vertices × 3);
 * (0, 0, 0) where a vertex's faces have no area. */
void sf_character_vertex_normals(const sf_character *c, const double *positions, double *normals);

/* The rig's ranges of the example poses' weights, pose 1 on (n_poses - 1
 * min, max pairs), or NULL: [0, 1] each (sf_regions_rig_weights' range). */
static inline const double *sf_character_example_ranges(const sf_character *c)
{
    return c->target_range ? c->target_range + 2 : NULL;
}

/* Rows of FP coordinates: out[p][3f + j] = pose p, feature f, axis j
 * (n_poses × 3·n_features, caller frees). */
double *sf_character_feature_matrix(const sf_character *c);

int sf_character_sketchable_count(const sf_character *c);

/* Deep copy of everything but the pose coordinates (dst->poses = NULL). */
sf_code sf_character_copy_topology(const sf_character *src, sf_character *dst,
                                   sf_error *err);

/* Whether a and b have the same vertex count and the same faces, vertex for
 * vertex (their FPs then transfer as they are). */
int sf_character_same_topology(const sf_character *a, const sf_character *b);

/* dst (a mesh read another way, e.g. a glTF import, without FPs yet) gets
 * src's FPs, groups and contours: src and dst must share the topology
 * (sf_character_same_topology), vertex for vertex. */
sf_code sf_character_copy_features(const sf_character *src, sf_character *dst, sf_error *err);

/* Whether chain (n vertices) can be group g's contour: g sketchable, at
 * least 2 vertices, each a vertex of the mesh, none the same as the one
 * before it (nor, in a closed group, the last the same as the first), and
 * running through the group's FP vertices in row order, the first vertex
 * the first FP's. Returns 1, or 0 with a sentence saying why in why (cap
 * bytes; why may be NULL). The model file checks a stored contour with it
 * too. */
int sf_contour_valid(const sf_character *c, int g, const int *chain, int n, char *why,
                     size_t cap);

/* Where group g's FPs lie on its contour: pos[j] is the index in the chain
 * of FP first+j's vertex (each the first occurrence after the previous FP's,
 * pos[0] = 0). Returns 1, or 0 if the group has no valid contour. */
int sf_contour_fp_positions(const sf_character *c, int g, int *pos);

#endif
