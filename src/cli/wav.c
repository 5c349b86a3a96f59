/* visemed — audio files through libsndfile (see wav.h).
 *
 * Decoding is libsndfile's (its MPEG, Vorbis, Opus and FLAC codecs in
 * Debian 12's 1.2); this file averages the channels to one and, for a rate
 * the pipeline does not take, resamples with libsoxr as the samples are
 * read, so that a long file is never held whole. */
#include <errno.h>
#include <math.h>
#include <sndfile.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#ifdef VM_HAVE_SOXR
#include <soxr.h>
#endif

#include "wav.h"

#define BLOCK_FRAMES 4096 /* frames decoded at a time */
#define MAX_CHANNELS 64

struct vm_wav {
	SNDFILE *f;
	SF_INFO info;
	int out_rate;
	uint64_t out_frames; /* promised by vm_wav_frames */
	uint64_t given;      /* returned so far */
	float *in;           /* BLOCK_FRAMES * channels, interleaved */
	float *mono;         /* BLOCK_FRAMES: downmixed, waiting for the resampler */
	size_t mono_len, mono_pos;
	bool in_end; /* the decoder has given everything */
#ifdef VM_HAVE_SOXR
	soxr_t soxr; /* NULL: no resampling */
#endif
	bool flushed;
	char note[160];
};

/* A file that starts with bytes no decoder knows: said in words. */
static const char *unreadable(const char *path)
{
	const char *dot = strrchr(path, '.');
	if (dot && (!strcasecmp(dot, ".mp3") || !strcasecmp(dot, ".mpga")))
		return "not a readable MP3 file (corrupt, or not MPEG audio)";
	return "not an audio file libsndfile can read (WAV, FLAC, Ogg Vorbis, Opus, MP3, AIFF "
	       "...)";
}

int vm_wav_open(const char *path, struct vm_wav **out, char *why, size_t why_len)
{
	struct vm_wav *w = calloc(1, sizeof *w);
	if (!w) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	FILE *probe = fopen(path, "rb");
	if (!probe) {
		int e = errno;
		snprintf(why, why_len, "cannot open: %s", strerror(e));
		free(w);
		return -e;
	}
	int c = fgetc(probe);
	fclose(probe);
	if (c == EOF) {
		snprintf(why, why_len, "empty file (0 bytes, no audio)");
		free(w);
		return -EINVAL;
	}
	w->f = sf_open(path, SFM_READ, &w->info);
	if (!w->f) {
		/* libsndfile's reason after a decoder gave up on a file that
		 * opened ("does not exist or is not a regular file") misleads */
		const char *detail = sf_strerror(NULL);
		if (strstr(detail, "regular file"))
			snprintf(why, why_len, "%s", unreadable(path));
		else
			snprintf(why, why_len, "%s: %s", unreadable(path), detail);
		free(w);
		return -EINVAL;
	}
	int e = -EINVAL;
	int ch = w->info.channels, rate = w->info.samplerate;
	if (ch < 1 || ch > MAX_CHANNELS) {
		snprintf(why, why_len, "%d channels; visemed reads 1 to %d", ch, MAX_CHANNELS);
		goto fail;
	}
	if (rate < 1000 || rate > 384000) {
		snprintf(why, why_len, "sample rate %d Hz is not speech audio (1000-384000 Hz)",
			 rate);
		goto fail;
	}
	if (w->info.frames <= 0 || w->info.frames == SF_COUNT_MAX) {
		snprintf(why, why_len, "no audio (zero samples)");
		goto fail;
	}
	w->out_rate = rate < VM_WAV_MIN_RATE_HZ ? VM_WAV_MIN_RATE_HZ
		      : rate > VM_WAV_MAX_RATE_HZ ? VM_WAV_MAX_RATE_HZ
						  : rate;
	w->out_frames = (uint64_t)w->info.frames;
	if (w->out_rate != rate)
		w->out_frames = (uint64_t)llround((double)w->info.frames * w->out_rate / rate);
	w->in = malloc((size_t)BLOCK_FRAMES * (size_t)ch * sizeof *w->in);
	w->mono = malloc(BLOCK_FRAMES * sizeof *w->mono);
	if (!w->in || !w->mono) {
		snprintf(why, why_len, "out of memory");
		e = -ENOMEM;
		goto fail;
	}
	if (w->out_rate != rate) {
#ifdef VM_HAVE_SOXR
		/* HQ: 20-bit precision, a passband to 91% of the lower
		 * Nyquist, linear phase, so that the frames keep their time */
		soxr_io_spec_t io = soxr_io_spec(SOXR_FLOAT32_I, SOXR_FLOAT32_I);
		soxr_quality_spec_t q = soxr_quality_spec(SOXR_HQ, 0);
		soxr_error_t se;
		w->soxr = soxr_create(rate, w->out_rate, 1, &se, &io, &q, NULL);
		if (!w->soxr) {
			snprintf(why, why_len, "cannot resample %d Hz to %d Hz: %s", rate,
				 w->out_rate, se ? se : "libsoxr failed");
			goto fail;
		}
#else
		snprintf(why, why_len, "sample rate %d Hz is outside 8000-48000 Hz and this build "
				       "has no libsoxr to resample it (sox IN -r 48000 OUT)", rate);
		goto fail;
#endif
	}
	size_t at = 0;
	if (ch > 1)
		at += (size_t)snprintf(w->note, sizeof w->note, "%d channels averaged to mono", ch);
	if (w->out_rate != rate)
		snprintf(w->note + at, sizeof w->note - at, "%s%d Hz resampled to %d Hz",
			 at ? "; " : "", rate, w->out_rate);
	*out = w;
	return 0;
fail:
	vm_wav_close(w);
	return e;
}

double vm_wav_rate_hz(const struct vm_wav *w)
{
	return w->out_rate;
}

uint64_t vm_wav_frames(const struct vm_wav *w)
{
	return w->out_frames;
}

const char *vm_wav_note(const struct vm_wav *w)
{
	return w->note[0] ? w->note : NULL;
}

/* Up to n frames of the file, averaged to mono, into x.  0 at its end (or
 * at a decoding error: the audio before it is kept). */
static size_t decode(struct vm_wav *w, float *x, size_t n)
{
	if (w->in_end)
		return 0;
	if (n > BLOCK_FRAMES)
		n = BLOCK_FRAMES;
	int ch = w->info.channels;
	sf_count_t k = sf_readf_float(w->f, ch == 1 ? x : w->in, (sf_count_t)n);
	if (k <= 0) {
		w->in_end = true;
		return 0;
	}
	if (ch > 1) {
		for (sf_count_t i = 0; i < k; i++) {
			float sum = 0;
			for (int j = 0; j < ch; j++)
				sum += w->in[(size_t)i * (size_t)ch + (size_t)j];
			x[i] = sum / (float)ch;
		}
	}
	return (size_t)k;
}

size_t vm_wav_read(struct vm_wav *w, float *x, size_t n)
{
	if (w->given >= w->out_frames)
		return 0;
	if (n > w->out_frames - w->given)
		n = (size_t)(w->out_frames - w->given);
	size_t got = 0;
#ifdef VM_HAVE_SOXR
	if (w->soxr) {
		while (got == 0 && !w->flushed) {
			if (w->mono_pos == w->mono_len && !w->in_end) {
				w->mono_len = decode(w, w->mono, BLOCK_FRAMES);
				w->mono_pos = 0;
			}
			size_t idone = 0, odone = 0;
			bool last = w->mono_pos == w->mono_len && w->in_end;
			soxr_process(w->soxr, last ? NULL : w->mono + w->mono_pos,
				     w->mono_len - w->mono_pos, &idone, x, n, &odone);
			w->mono_pos += idone;
			got = odone;
			if (last && odone == 0)
				w->flushed = true;
		}
	} else
#endif
		got = decode(w, x, n);
	if (got == 0) {
		/* the resampler's rounding, or a decoder that gave less than
		 * it announced: silence to the promised length */
		got = n;
		memset(x, 0, n * sizeof *x);
		if (!w->flushed && !w->in_end)
			got = 0;
	}
	w->given += got;
	return got;
}

void vm_wav_close(struct vm_wav *w)
{
	if (!w)
		return;
#ifdef VM_HAVE_SOXR
	soxr_delete(w->soxr);
#endif
	if (w->f)
		sf_close(w->f);
	free(w->in);
	free(w->mono);
	free(w);
}

int vm_wav_write_s16(const char *path, const int16_t *x, size_t n, int rate_hz, char *why,
		     size_t why_len)
{
	SF_INFO info = {.samplerate = rate_hz, .channels = 1,
			.format = SF_FORMAT_WAV | SF_FORMAT_PCM_16};
	SNDFILE *f = sf_open(path, SFM_WRITE, &info);
	if (!f) {
		snprintf(why, why_len, "cannot write: %s", sf_strerror(NULL));
		return -EIO;
	}
	sf_count_t k = sf_write_short(f, x, (sf_count_t)n);
	int rc = sf_close(f);
	if (k != (sf_count_t)n || rc != 0) {
		snprintf(why, why_len, "write failed: %s", sf_strerror(NULL));
		return -EIO;
	}
	return 0;
}
