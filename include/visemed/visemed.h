/* visemed — expressive speech animation as a library (libvisemed).
 *
 * Audio and timed phonemes in, viseme weights out, after Charalambous, Yumak
 * and van der Stappen, "Audio-driven Emotional Speech Animation" (2018).
 * Most programs need only visemed/pipeline.h; the stages it is built of are
 * public too, one header each:
 *
 *   analyser.h   pitch and intensity track of the audio
 *   phoneme.h    phoneme symbols in five alphabets -> one phone inventory
 *   model.h      visemes, phone -> viseme map, voice profiles, emotions
 *   weights.h    expressive weights from pitch and intensity (Eq. 1-2)
 *   coart.h      co-articulation envelopes and how they combine
 *   scheduler.h  the incremental scheduler with lookahead
 *   encode.h     frames and messages as JSON and CSV
 *   retarget.h   output sets: the visemes as a rig's names (ARKit, VRM ...)
 *   pipeline.h   all of the above for one voice
 *
 * The error convention, for every function of these headers:
 *   - a function that can fail returns int: 0 on success (or a count, length
 *     or index, never negative), a negative errno value on failure: -EINVAL
 *     for bad arguments or input, -ENOMEM, -ERANGE for a value outside what
 *     is kept, -ENOENT for an unknown name, -ENOSPC for a full buffer or
 *     queue, and the few others each function lists;
 *   - where a failure needs words, the function takes `char *why, size_t
 *     why_len` and writes one line there (what was wrong and what to do);
 *   - constructors are `int vm_X_new(config, struct vm_X **out ...)`: *out is
 *     set on success only; vm_X_free(NULL) does nothing;
 *   - functions that cannot fail return void or their value.
 *
 * Real-time safety: functions tagged [RT] never allocate, lock, log or do
 * I/O.  Units are in the names: _s seconds of media time, _ns monotonic wall
 * time, _hz, _db.
 */
#ifndef VISEMED_VISEMED_H
#define VISEMED_VISEMED_H

#include "visemed/analyser.h"
#include "visemed/coart.h"
#include "visemed/encode.h"
#include "visemed/model.h"
#include "visemed/phoneme.h"
#include "visemed/pipeline.h"
#include "visemed/retarget.h"
#include "visemed/scheduler.h"
#include "visemed/weights.h"

/* The library's version, "MAJOR.MINOR.PATCH". */
#ifdef __cplusplus
extern "C" {
#endif
const char *vm_version(void);
#ifdef __cplusplus
}
#endif

#endif
