/* visemed — pitch and intensity analyser.
 *
 * The analyser turns a mono PCM stream, pushed in chunks of any size, into a
 * track at a fixed hop (10 ms by default): per frame an F0 estimate with a
 * voicing decision and an intensity in dB.  Every later stage of visemed reads
 * this track: the expressive model takes the mean F0 and intensity of each
 * phoneme, and the reference range it compares them with (weights.h).
 *
 * Pitch: Boersma's autocorrelation method (as in Praat's "To Pitch (ac)"),
 * run on the signal decimated to 8-16 kHz, with a fixed-lag Viterbi path
 * finder so that it can run live.  Intensity: Praat's "To Intensity" (mean
 * energy under a Kaiser-like window of 6.4 / f0_min seconds, mean removed).
 * docs/ANALYSER.md explains the choices; src/pitch.c and src/intensity.c cite
 * the sources.
 *
 * Units: intensity_db is dB re 2e-5, with a full-scale sample value (1.0 for
 * float input, 32768 for 16-bit input) taken as one unit of pressure, so a
 * full-scale sine reads 10*log10(0.5 / 4e-10) = 90.97 dB.  This is exactly
 * what Praat reports for the same file.
 *
 * Frame n stands for media time (n + 0.5) * time_step_s: the centre of its
 * analysis windows, counted from the first sample pushed.
 *
 * Thread safety: an analyser is used on the thread that created it.  The
 * analysers one thread creates share read-only tables, the FFT's plans and
 * scratch arrays (they take turns with them, so they stay in the
 * cache); analysers of different threads share nothing but the read-only
 * tables.
 *
 * Real-time safety: all memory is allocated in vm_analyser_new().  The
 * functions marked [RT] never allocate, lock, log or do I/O, and take time
 * bounded by the number of samples and frames involved.
 *
 * Errors follow the convention of visemed/visemed.h: 0 or a count on
 * success, a negative errno on failure, a reason in why[] where one helps.
 */
#ifndef VISEMED_ANALYSER_H
#define VISEMED_ANALYSER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Analyser settings.  Fill with vm_analyser_config_init() and change what you
 * need, so that new fields keep their defaults. */
struct vm_analyser_config {
	double sample_rate_hz; /* 8000 ... 48000 */
	double time_step_s;    /* hop between frames; default 0.01 */
	double f0_min_hz;      /* pitch floor; default 75 */
	double f0_max_hz;      /* pitch ceiling; default 600 */
	/* Boersma (1993) / Praat path-finder constants, Praat's defaults. */
	double silence_threshold;    /* 0.03 */
	double voicing_threshold;    /* 0.45 */
	double octave_cost;          /* 0.01 per octave */
	double octave_jump_cost;     /* 0.35 */
	double voiced_unvoiced_cost; /* 0.14 */
	/* Frames the path finder waits before deciding a frame (live latency:
	 * path_lag_frames * time_step_s).  Default 5. */
	int path_lag_frames;
	/* Finished frames kept for the interval queries.  Default 10 s. */
	double history_s;
	/* The "global peak" that Praat takes over the whole file, for the
	 * silence threshold, is taken over this much recent audio.
	 * Default 10 s. */
	double peak_window_s;
};

/* One finished frame of the track. */
struct vm_track_frame {
	double time_s;      /* media time of the window centre */
	float f0_hz;        /* 0 when unvoiced */
	float intensity_db; /* dB re 2e-5 (see above); -300 for digital silence */
	bool voiced;
};

/* Mean values over an interval of media time. */
struct vm_interval_stats {
	size_t n_frames;     /* frames whose centre lies in the interval */
	size_t n_voiced;     /* of those, voiced */
	double f0_mean_hz;   /* mean over the voiced frames; 0 when n_voiced == 0 */
	double intensity_db; /* energy mean (as Praat's "Get mean", energy
	                      * averaging); -300 when n_frames == 0 */
};

struct vm_analyser;

/* Fills *config with the defaults above, for the given rate. */
void vm_analyser_config_init(struct vm_analyser_config *config, double sample_rate_hz);

/* Checks a configuration.  Returns 0, or -EINVAL with the reason (why may be
 * NULL). */
int vm_analyser_config_check(const struct vm_analyser_config *config, char *why, size_t why_len);

/* Creates an analyser.  Returns 0 and stores it in *out, or a negative errno
 * (-EINVAL for a bad configuration, -ENOMEM) and leaves *out untouched.
 * Main thread only: may create FFT plans (FFTW's planner is not thread-safe). */
int vm_analyser_new(const struct vm_analyser_config *config, struct vm_analyser **out);

/* Frees the analyser and everything it owns.  NULL is allowed. */
void vm_analyser_free(struct vm_analyser *a);

/* Back to the state right after creation (a new stream), without allocating.
 * [RT] */
void vm_analyser_reset(struct vm_analyser *a);

/* Appends samples to the stream and analyses every frame that became
 * computable.  16-bit samples are scaled by 1/32768.  Returns 0, or -EPIPE
 * after vm_analyser_finish().  [RT] */
int vm_analyser_push_s16(struct vm_analyser *a, const int16_t *samples, size_t n);
int vm_analyser_push_f32(struct vm_analyser *a, const float *samples, size_t n);

/* Ends the stream: the frames whose centre lies before the end of the audio
 * are completed as if silence followed, and the path finder decides them all.
 * Further pushes fail until vm_analyser_reset().  [RT] */
void vm_analyser_finish(struct vm_analyser *a);

/* Number of finished frames since the start of the stream (frames 0 ..
 * count-1 are final; the oldest may have left the history).  [RT] */
size_t vm_analyser_frames_ready(const struct vm_analyser *a);

/* Copies finished frame `index`.  Returns 0, -ERANGE if it is not finished
 * yet or no longer kept.  [RT] */
int vm_analyser_frame(const struct vm_analyser *a, size_t index, struct vm_track_frame *out);

/* How much audio past a frame's centre the analyser needs before that frame
 * is final: half the longest window plus the path-finder lag.  [RT] */
double vm_analyser_latency_s(const struct vm_analyser *a);

/* The hop between frames (config time_step_s). */
double vm_analyser_time_step_s(const struct vm_analyser *a);

/* Media time of frame n's centre. */
double vm_analyser_frame_time_s(const struct vm_analyser *a, size_t n);

/* Means over the finished frames whose centre lies in [t0_s, t1_s).  Frames
 * not finished yet or no longer kept are left out (n_frames tells how many
 * were used).  [RT] */
void vm_analyser_interval(const struct vm_analyser *a, double t0_s, double t1_s,
			  struct vm_interval_stats *out);

#ifdef __cplusplus
}
#endif

#endif
