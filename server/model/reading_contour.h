/* The contour of a stroke's reading as a pose has it, and how far a stroke
 * lies from it: what an animator judges a stroke by (did the face become
 * what I drew?). A contour point is the character's contour vertex
 * (contours.tsv) on the neutral, moved as the FPs on either side of it along
 * the chain moved, blended by arc length along the neutral's chain: a
 * function of the FPs alone, cheap enough to score every candidate placement
 * of a request, and within the model's own error of the posed mesh's
 * vertex. */
#ifndef SF_READING_CONTOUR_H
#define SF_READING_CONTOUR_H

#include "labeling.h"
#include "model.h"
#include "view.h"

/* Group g's contour arc lengths on the neutral: cum[k] up to chain index k,
 * cum[contour_n] round a closed loop (contour_n + 1 entries). */
void sf_contour_neutral_lengths(const sf_model *m, int g, double *cum);

/* Chain point k of group g's contour under the FPs fps (3·n_features).
 * pos: the group's FPs' chain indices (sf_contour_fp_positions); cum: as
 * sf_contour_neutral_lengths gives. */
void sf_contour_point(const sf_model *m, int g, const int *pos, const double *cum,
                      const double *fps, int k, double out[3]);

/* Mean distance from n view points pts (2 each) to the polyline poly of
 * m ≥ 1 points (one point: the distance to it); 0 without points. */
double sf_mean_distance_to_polyline(const double *pts, int n, const double *poly, int m);

/* Mean distance in the view from the stroke's points to the contour of
 * reading r (first FP to last; the way round that passes the FPs between
 * on a loop) under fps; -1 where the group has no contour. */
double sf_reading_contour_distance(const sf_model *m, const sf_reading *r, const double *fps,
                                   const sf_view *view, const sf_stroke *stroke);

#endif
