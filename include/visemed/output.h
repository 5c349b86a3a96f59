/* visemed — encoding frames for the outside: the protocol's JSON messages
 * (docs/PROTOCOL.md) and CSV rows.  `visemed render --format json` and the
 * daemon write frames with the same function, so their bytes agree.
 *
 * Allocation-free: the caller owns the buffer.  [RT]
 */
#ifndef VISEMED_OUTPUT_H
#define VISEMED_OUTPUT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "visemed/scheduler.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Digits after the decimal point of weights and times: 1e-6 resolution. */
#define VM_OUTPUT_DECIMALS 6

/* {"type":"frame","seq":S,"t":T,"w":[...]} plus "f0_hz" and "intensity_db"
 * when with_audio.  Returns the length written (NUL-terminated), or -1 when
 * cap is too small. */
int vm_output_frame_json(char *buf, size_t cap, uint64_t seq, const struct vm_frame_out *f,
			 int n_weights, bool with_audio);

/* time_s,f0_hz,intensity_db,w0,w1,...\n  Returns the length or -1. */
int vm_output_frame_csv(char *buf, size_t cap, const struct vm_frame_out *f, int n_weights);

/* Room a frame message of n weights needs at most. */
size_t vm_output_frame_max(int n_weights);

#ifdef __cplusplus
}
#endif

#endif
