/* Keyframe animations as glTF 2.0 binary (.glb), plain accessors (no Draco):
 * the character's mesh with one morph target per keyframe and one animation
 * that drives the target weights frame by frame.
 *
 *   mesh 0, one primitive: POSITION = the base mesh (float32 VEC3, min/max),
 *     indices UNSIGNED_INT, triangles fanned from each of the character's
 *     polygons (v0 v_k v_{k+1}) in OBJ vertex order; targets[i].POSITION =
 *     keyframe mesh i − base (float32 VEC3 displacements, min/max);
 *     mesh.weights = the initial weights, mesh.extras.targetNames = labels.
 *   node 0 (mesh 0, "scale": [0.01, 0.01, 0.01]) in scene 0: the model is in
 *     centimetres and glTF in metres, so the node scales the face to life
 *     size; the accessors themselves stay in cm.
 *   animation 0: one sampler, input = frame times (float32 s, min/max),
 *     output = n_frames × n_targets weights (float32), interpolation LINEAR;
 *     one channel, target node 0, path "weights".
 *   NORMAL: the base's vertex normals, targets[i].NORMAL: mesh i's minus the
 *     base's (blended linearly by viewers); one default material.
 *   BIN chunk: base positions, indices, the targets, times, weights, the
 *     base's normals, the normal deltas, in that order, each in its own
 *     buffer view.
 *
 * A viewer shows base + Σ_i w_i (mesh_i − base), which is Σ_i w_i mesh_i
 * whenever Σ_i w_i = 1, as spline weights do (animation.h): the base can be
 * any mesh; sf_gltf_keyframe_animation uses the neutral. Between frames a
 * viewer interpolates the weights linearly. */
#ifndef SF_GLTF_ANIMATION_H
#define SF_GLTF_ANIMATION_H

#include "animation.h"
#include "character.h"
#include "gltf_export.h"
#include "model.h"
#include "sf_error.h"

typedef struct sf_gltf_morph_animation {
    const sf_character *character;  /* faces and n_vertices; its name names the node */
    const double *base;             /* n_vertices×3 */
    int n_targets;                  /* 1 .. SF_ANIM_MAX_KEYFRAMES */
    const double *targets;          /* n_targets × n_vertices×3 whole meshes (the
                                       file stores target − base) */
    const char (*target_names)[SF_NAME_LEN]; /* n_targets, or NULL; empty: "key<i>" */
    const double *target_ranges;    /* n_targets × 2 (min, max): the rig's weight ranges,
                                       written as mesh.extras.targetRanges; NULL: none */
    const double *initial_weights;  /* n_targets, or NULL: the first frame's */
    int n_frames;                   /* 1 .. SF_ANIM_MAX_FRAMES */
    const double *times;            /* n_frames s, ≥ 0, strictly increasing in float32 */
    const double *weights;          /* n_frames × n_targets, finite */
} sf_gltf_morph_animation;

/* Write a into out (sf_gltf_buf as in gltf_export.h: zero it before first
 * use, free(out->data) when done). Refuses non-finite coordinates or
 * weights, negative or non-increasing times, and files over 4 GiB. */
sf_code sf_gltf_write_morph_animation(const sf_gltf_morph_animation *a, sf_gltf_buf *out,
                                      sf_error *err);

/* The whole pipeline for sorted keyframes k of FP poses (k->dim =
 * 3·n_features): keyframe meshes by sf_model_fps_to_mesh (or k->meshes), the neutral as
 * base, frames at fps (sf_animation_frames), labels as target names.
 * Exact when the FP → mesh map is affine (m->dual.map.k == 1, the default);
 * with several mapping components the frames blend the keyframe meshes,
 * where posing each frame's FPs could pick another component. Keyframe
 * times must be ≥ 0 (glTF animation times are). *n_frames may be NULL. */
sf_code sf_gltf_keyframe_animation(const sf_model *m, const sf_keyframes *k, double fps,
                                   sf_gltf_buf *out, int *n_frames, sf_error *err);

/* The same animation as weight curves on the rig's own targets: the
 * character's example poses (for an imported glTF, its shape keys), named
 * as they are, with their ranges, so the file drops onto the artist's rig.
 * Frame by frame, the weights (each within its range,
 * sf_character.target_range) whose blend of the examples best reproduces
 * the frame's mesh (bounded least squares, sf_regions_rig_weights); a viewer
 * interpolates them linearly between frames. *worst_rms_cm (may be NULL):
 * the largest frame's RMS vertex distance left by the fit. */
sf_code sf_gltf_rig_animation(const sf_model *m, const sf_keyframes *k, double fps,
                              sf_gltf_buf *out, int *n_frames, double *worst_rms_cm,
                              sf_error *err);

#endif
