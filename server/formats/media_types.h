/* The media types sketchface speaks, named once (HTTP negotiation, replies,
 * static files). */
#ifndef SF_MEDIA_TYPES_H
#define SF_MEDIA_TYPES_H

#define SF_MEDIA_DRACO "application/x-draco"      /* a Draco bitstream (mesh or point cloud) */
#define SF_MEDIA_RAW "application/octet-stream"   /* float32 LE xyz, in the OBJ's order */
#define SF_MEDIA_OBJ "model/obj"
#define SF_MEDIA_GLB "model/gltf-binary"
#define SF_MEDIA_JSON "application/json"
#define SF_MEDIA_FRAMES "application/x-sketchface" /* binary-protocol frames (PROTOCOL.md) */

#endif
