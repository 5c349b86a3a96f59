/* visemed — output sets: the model's viseme weights retargeted to the names
 * a rig, an engine or an animation tool listens for (Oculus/Ready Player Me
 * visemes, ARKit blendshapes, VRM presets, Live2D parameters, Rhubarb's
 * mouth shapes).
 *
 * A set is a JSON file (docs/OUTPUTS.md explains every key): target names in
 * order, a matrix from the model's visemes to the targets (each target a sum
 * of weighted visemes plus a bias), an optional per-target curve, a clamping
 * range per target and, optionally, a one-hot rule: only the dominant target
 * is 1, with a minimum hold that keeps very short shapes from flickering.
 * The shipped sets (config/outputs/NAME.json) are compiled into the library,
 * so a name works without installation; anything containing a '/' or ending
 * in ".json" is read as a file.
 *
 * A loaded set is immutable and bound to the model it was loaded against
 * (the matrix is resolved to that model's viseme indices): whoever applies
 * it must feed that model's weights.  A set with a one-hot rule has state
 * (what it shows now, for how long); the state lives in a struct
 * vm_retarget_state, one per stream of frames (one per session and set:
 * every consumer of a session that asked for the same set reads the one
 * result of one vm_retarget_apply per tick).  For a set without state the
 * state may be NULL.
 *
 * Memory: vm_retarget_load and vm_retarget_state_new allocate; apply and
 * reset never do.  Thread safety: a set may be shared by threads; a state
 * belongs to one thread.
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] (naming the file
 * and the key) where one helps.
 */
#ifndef VISEMED_RETARGET_H
#define VISEMED_RETARGET_H

#include <stdbool.h>
#include <stddef.h>

#include "visemed/model.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Targets of one set at most, and the length of a target name. */
#define VM_RETARGET_MAX_TARGETS 64
#define VM_RETARGET_NAME_MAX 40

/* The set every session and `visemed render` use unless told otherwise:
 * the model's own visemes, unchanged. */
#define VM_RETARGET_DEFAULT "visemes"

struct vm_retarget;
struct vm_retarget_state;

/* A shipped set by name ("arkit") or a user's file by path ("./rig.json",
 * "/etc/visemed/rig.json"), resolved against model m, stored in *out.
 * -ENOENT for an unknown name or a missing file, -EINVAL for a malformed
 * set (why names the file and the key), -ENOMEM.  Not [RT]. */
int vm_retarget_load(const char *name_or_path, const struct vm_model *m,
		     struct vm_retarget **out, char *why, size_t why_len);

/* The same from JSON text (comments allowed); `source` names it in errors
 * (a path or a set's name). */
int vm_retarget_parse(const char *json, size_t len, const char *source,
		      const struct vm_model *m, struct vm_retarget **out, char *why,
		      size_t why_len);

/* NULL is allowed. */
void vm_retarget_free(struct vm_retarget *r);

/* The number of targets, and target i's name (0 <= i < count; borrowed,
 * valid while r lives). */
int vm_retarget_count(const struct vm_retarget *r);
const char *vm_retarget_name(const struct vm_retarget *r, int i);

/* The set's name: its "name" key, else the shipped name or the file's
 * base name without ".json". */
const char *vm_retarget_set_name(const struct vm_retarget *r);

/* True when the set keeps state between frames (a one-hot rule): its
 * stream then needs a vm_retarget_state. */
bool vm_retarget_has_state(const struct vm_retarget *r);

/* True for the set "targets": "visemes" (the shipped `visemes`): out[] is
 * the model's weights unchanged, so a caller may use them as they are. */
bool vm_retarget_identity(const struct vm_retarget *r);

/* True for a one-hot set: out[] is 1 at one target and 0 elsewhere, and
 * vm_retarget_shape() says which. */
bool vm_retarget_one_hot(const struct vm_retarget *r);

/* State of one stream of frames at fps frames per second (the rules' times
 * are in seconds).  -EINVAL for fps <= 0, -ENOMEM. */
int vm_retarget_state_new(const struct vm_retarget *r, double fps,
			  struct vm_retarget_state **out);
void vm_retarget_state_free(struct vm_retarget_state *s);
/* A new utterance: as just made.  [RT] */
void vm_retarget_state_reset(struct vm_retarget_state *s);
/* The target a one-hot state shows now (its index), or -1 before the first
 * frame.  [RT] */
int vm_retarget_shape(const struct vm_retarget_state *s);

/* One frame: viseme_weights has the model's n_visemes weights, out gets
 * vm_retarget_count(r) values, each within its target's range.  s is the
 * stream's state (NULL allowed for a set without state).  viseme_weights
 * and out may not overlap.  [RT] */
void vm_retarget_apply(const struct vm_retarget *r, struct vm_retarget_state *s,
		       const float *viseme_weights, float *out);

/* The names of the shipped sets, in a fixed order: writes up to cap of them
 * to names (static strings) and returns how many there are in all. */
int vm_retarget_list(const char **names, int cap);

/* The JSON text of a shipped set, or NULL for an unknown name. */
const char *vm_retarget_builtin_json(const char *name);

#ifdef __cplusplus
}
#endif

#endif
