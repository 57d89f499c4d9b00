/* Renderer structs shared by the host (C++) and OpenCL C: the per-frame view and classification
 * parameters and the per-tile descriptor of vs_render_splat, and the compositor's tile list.
 * C99; 4-byte fields only, float vectors as arrays (float3 is 16 bytes in OpenCL C). */
#ifndef VS_SHARED_RENDER_H
#define VS_SHARED_RENDER_H

#include "types.h"

#define VS_RENDER_MAX_ISO 8

/* Frame flags. */
#define VS_RENDER_ORTHO 1u
#define VS_RENDER_GAUSSIAN 2u  /* classify through the (mu, sigma) table, else V(mu) */
#define VS_RENDER_OCCLUSION 4u /* rays start from the opacity in front of the tile (prior) */

/* One frame at one level. Rays are in that level's voxel index space (voxel i's centre at i):
 * ray(a, b) = origin + a * right + b * up (orthographic) or origin (perspective), direction
 * forward + a * right + b * up (perspective) or forward, for a = 2 (px + 0.5) / W - 1 and
 * b = 1 - 2 (py + 0.5) / H. worldPerT[0] + worldPerT[1] a^2 + worldPerT[2] b^2 is the squared
 * world length of one unit of the ray parameter, in level-0 voxel lengths. */
typedef struct VsRenderFrame {
    vs_f32 origin[4];
    vs_f32 forward[4];
    vs_f32 right[4];
    vs_f32 up[4];
    vs_f32 worldPerT[4];
    vs_f32 lightDir[4]; /* in voxel space, unit, pointing towards the light */
    vs_i32 dims[4];     /* the level's extent */
    vs_u32 width, height;
    vs_u32 flags;
    vs_u32 isoCount;
    vs_f32 valueMin, valueMax; /* the tables' value range */
    vs_u32 tfSize;             /* samples of the 1D table over [valueMin, valueMax] */
    vs_u32 muSize, sigmaSize;  /* the 2D table: mu rows of sigma columns, sigma axis quadratic */
    vs_f32 sigmaMax;
    vs_f32 ambient, diffuse, specular, shininess;
    vs_f32 isoValue[VS_RENDER_MAX_ISO];
    vs_f32 isoColor[VS_RENDER_MAX_ISO * 4]; /* premultiplied RGBA per crossing */
    /* Samples of table opacity <= opacityFloor are not composited (0: only transparent ones). */
    vs_f32 opacityFloor;
    vs_u32 reserved[3];
} VsRenderFrame;

/* Tile flags. */
#define VS_TILE_UNIFORM 1u /* no payload: constant (uniformMu, uniformSigma) */
#define VS_TILE_SIGMA 2u   /* the payload holds (mu, sigma) pairs, else mu alone */
#define VS_TILE_CELLS 4u   /* cellOffset locates a bit per cell of the owned voxels */

/* Empty-space cells inside a brick: VS_RENDER_CELL^3 voxels each. */
#define VS_RENDER_CELL_LOG2 1
#define VS_RENDER_CELL (1 << VS_RENDER_CELL_LOG2)

/* One brick to draw into its own tile: the pixel rectangle, where its output starts, where its
 * payload starts (floats, x fastest; with VS_TILE_SIGMA a (mu, sigma) pair per voxel), the voxels
 * the payload holds (boxLo..boxHi, half-open) and the voxels it owns (ownLo..ownHi), and the
 * axis whose slices are its sheets. */
typedef struct VsRenderTile {
    vs_i32 rect[4]; /* x, y, w, h */
    vs_u32 pixelOffset;
    vs_u32 dataOffset;
    vs_u32 flags;
    vs_i32 major;
    vs_i32 boxLo[4];
    vs_i32 boxHi[4];
    vs_i32 ownLo[4];
    vs_i32 ownHi[4];
    vs_f32 uniformMu, uniformSigma;
    /* With VS_TILE_CELLS: the first word of the tile's cell bits (one per VS_RENDER_CELL^3 cell of
     * the owned voxels, x fastest; clear = nothing in it can show, so its samples are not taken).
     */
    vs_u32 cellOffset;
    vs_u32 reserved;
    /* Bit k: sheet ownLo[major] + k can show something (a visible value or an isovalue in its
     * cell); clear bits are skipped without sampling (empty space inside a drawn brick). */
    vs_u32 sheetMask[4];
    /* The owned voxels that can show something (the bounding box of the kept cells, inside
     * ownLo..ownHi): rays are clipped to it, so that empty margins of a brick cost no steps. */
    vs_i32 clipLo[4];
    vs_i32 clipHi[4];
} VsRenderTile;

/* One launch of the ray marcher (raymarch.cl): a chunk of the frame's bricks, whole occlusion
 * slabs in front-to-back order. brickOf maps each brick of the level's grid (x fastest) to its
 * descriptor, or -1 where the chunk draws nothing; rays are clipped to the voxels the chunk's
 * kept cells can reach (clipLo..clipHi) and only the pixels of its bricks' rectangle march. */
typedef struct VsMarchChunk {
    vs_i32 grid[4];   /* bricks per axis */
    vs_i32 clipLo[4]; /* owned voxels of the chunk's kept cells (their bounding box) */
    vs_i32 clipHi[4];
    vs_i32 rect[4];   /* pixels: x, y, w, h */
    vs_i32 brickLog2; /* the brick size, 2^brickLog2 */
    vs_u32 reserved[3];
} VsMarchChunk;

#define VS_RENDER_FRAME_SIZE 344
#define VS_RENDER_TILE_SIZE 160

#ifdef __cplusplus
#include <cstddef>
static_assert(sizeof(VsRenderFrame) == VS_RENDER_FRAME_SIZE, "VsRenderFrame size");
static_assert(offsetof(VsRenderFrame, width) == 112, "VsRenderFrame::width");
static_assert(offsetof(VsRenderFrame, isoValue) == 168, "VsRenderFrame::isoValue");
static_assert(offsetof(VsRenderFrame, opacityFloor) == 328, "VsRenderFrame::opacityFloor");
static_assert(sizeof(VsRenderTile) == VS_RENDER_TILE_SIZE, "VsRenderTile size");
static_assert(sizeof(VsMarchChunk) == 80, "VsMarchChunk size");
static_assert(offsetof(VsRenderTile, boxLo) == 32, "VsRenderTile::boxLo");
static_assert(offsetof(VsRenderTile, uniformMu) == 96, "VsRenderTile::uniformMu");
static_assert(offsetof(VsRenderTile, cellOffset) == 104, "VsRenderTile::cellOffset");
static_assert(offsetof(VsRenderTile, sheetMask) == 112, "VsRenderTile::sheetMask");
static_assert(offsetof(VsRenderTile, clipLo) == 128, "VsRenderTile::clipLo");
#endif

#endif /* VS_SHARED_RENDER_H */
