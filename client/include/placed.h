/* placed wire contract, for C and C++ users of iceoryx2 (0.10).
 *
 * The same bytes as the Rust types in client/src/wire.rs (a test compiles this header and
 * checks every size and offset against Rust). Services, under <namespace>/<camera>/:
 *   frames        publish-subscribe, payload uint8_t[] (slice), user header placed_FrameHeader
 *   localisation  publish-subscribe, payload placed_Localisation
 *   detections    publish-subscribe, payload placed_Detections
 *   stats         publish-subscribe, payload placed_Stats (history 1)
 * each with an event service of the same name (publishers notify after each send).
 * The iceoryx2 type names (IOX2_TYPE_NAME) are the PLACED_TYPE_NAME_* strings below; the frame
 * payload's type name is iceoryx2's built-in "u8".
 * Timestamps are CLOCK_MONOTONIC nanoseconds. Check `version` before reading the rest.
 */
#ifndef PLACED_H
#define PLACED_H

#include <stdint.h>

#define PLACED_WIRE_VERSION 1u
#define PLACED_NO_ID UINT64_MAX
#define PLACED_MAX_BOXES 128

#define PLACED_TYPE_NAME_FRAME_HEADER "placed::FrameHeader"
#define PLACED_TYPE_NAME_LOCALISATION "placed::Localisation"
#define PLACED_TYPE_NAME_DETECTIONS "placed::Detections"
#define PLACED_TYPE_NAME_STATS "placed::Stats"

/* Pixel formats. */
#define PLACED_PIXEL_RGB8 1u
#define PLACED_PIXEL_BGR8 2u

/* Localisation states. */
#define PLACED_LOC_OK 0u
#define PLACED_LOC_LOST 1u

/* Result status. */
#define PLACED_STATUS_OK 0u
#define PLACED_STATUS_REJECTED 1u
#define PLACED_STATUS_ERROR 2u

/* Result flags. */
#define PLACED_FLAG_FALLBACK 1u
#define PLACED_FLAG_LOST 2u
#define PLACED_FLAG_UNKNOWN_PLACE 4u
#define PLACED_FLAG_NO_EVENT 8u
#define PLACED_FLAG_MISS 16u
#define PLACED_FLAG_TRUNCATED 32u
#define PLACED_FLAG_MODEL_ERROR 64u
#define PLACED_FLAG_GENERIC_CHOSEN 128u

typedef struct placed_FrameHeader {
    uint32_t version;
    uint32_t pixel_format;
    uint32_t width;
    uint32_t height;
    uint32_t stride;
    uint32_t reserved;
    uint64_t sequence;
    uint64_t timestamp_ns;
    uint64_t frame_id;
} placed_FrameHeader;

typedef struct placed_Localisation {
    uint32_t version;
    uint32_t state;
    uint64_t sequence;
    uint64_t timestamp_ns;
    uint64_t map_frame;
    double x;
    double y;
    double yaw;
    uint32_t has_pose;
    float confidence;
} placed_Localisation;

typedef struct placed_DetBox {
    float x;
    float y;
    float w;
    float h;
    float score;
} placed_DetBox;

typedef struct placed_Detections {
    uint32_t version;
    uint32_t status;
    uint64_t frame_sequence;
    uint64_t frame_timestamp_ns;
    uint64_t frame_id;
    uint64_t localisation_sequence;
    uint64_t model_frame;
    uint32_t model_index;
    uint32_t flags;
    uint64_t received_ns;
    uint64_t published_ns;
    uint32_t lookup_ns;
    uint32_t pyramid_ns;
    uint32_t score_ns;
    uint32_t nms_ns;
    uint64_t frames_dropped;
    uint32_t n_boxes;
    uint32_t reserved;
    placed_DetBox boxes[PLACED_MAX_BOXES];
} placed_Detections;

/* The daemon's event counters since it started (each only grows while it runs). */
typedef struct placed_Counters {
    uint64_t frames_in;
    uint64_t frames_out;
    uint64_t frames_dropped;
    uint64_t frames_rejected;
    uint64_t loc_events;
    uint64_t loc_out_of_order;
    uint64_t loc_unknown;
    uint64_t loc_lost;
    uint64_t loc_rejected;
    uint64_t model_hits;
    uint64_t model_misses;
    uint64_t model_swaps;
    uint64_t model_prefetches;
    uint64_t model_errors;
    uint64_t fallback_frames;
} placed_Counters;

typedef struct placed_Stats {
    uint32_t version;
    uint32_t lru_models;
    uint64_t sequence;
    uint64_t timestamp_ns;
    uint64_t uptime_ns;
    placed_Counters counters;
    uint64_t daemon_p50_ns;
    uint64_t daemon_p99_ns;
    uint64_t daemon_max_ns;
    uint64_t e2e_p50_ns;
    uint64_t e2e_p99_ns;
    uint64_t e2e_max_ns;
    uint64_t lru_bytes;
} placed_Stats;

#ifdef __cplusplus
static_assert(sizeof(placed_FrameHeader) == 48, "placed_FrameHeader layout");
static_assert(sizeof(placed_Localisation) == 64, "placed_Localisation layout");
static_assert(sizeof(placed_Counters) == 120, "placed_Counters layout");
static_assert(sizeof(placed_Stats) == 208, "placed_Stats layout");
#else
_Static_assert(sizeof(placed_FrameHeader) == 48, "placed_FrameHeader layout");
_Static_assert(sizeof(placed_Localisation) == 64, "placed_Localisation layout");
_Static_assert(sizeof(placed_Counters) == 120, "placed_Counters layout");
_Static_assert(sizeof(placed_Stats) == 208, "placed_Stats layout");
#endif

#endif /* PLACED_H */
