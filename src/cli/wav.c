/* visemed — WAV files through libsndfile. */
#include <errno.h>
#include <sndfile.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wav.h"

struct vm_wav {
	SNDFILE *f;
	SF_INFO info;
};

static const char *subtype_name(int sub)
{
	switch (sub) {
	case SF_FORMAT_PCM_U8:
		return "8-bit unsigned PCM";
	case SF_FORMAT_PCM_S8:
		return "8-bit PCM";
	case SF_FORMAT_PCM_24:
		return "24-bit PCM";
	case SF_FORMAT_PCM_32:
		return "32-bit integer PCM";
	case SF_FORMAT_DOUBLE:
		return "64-bit float";
	case SF_FORMAT_ULAW:
		return "u-law";
	case SF_FORMAT_ALAW:
		return "A-law";
	case SF_FORMAT_IMA_ADPCM:
	case SF_FORMAT_MS_ADPCM:
		return "ADPCM";
	case SF_FORMAT_GSM610:
		return "GSM 6.10";
	default:
		return "a compressed encoding";
	}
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
		snprintf(why, why_len, "empty file (no audio)");
		free(w);
		return -EINVAL;
	}
	w->f = sf_open(path, SFM_READ, &w->info);
	if (!w->f) {
		snprintf(why, why_len, "not a readable WAV file (%s)", sf_strerror(NULL));
		free(w);
		return -EINVAL;
	}
	int major = w->info.format & SF_FORMAT_TYPEMASK;
	int sub = w->info.format & SF_FORMAT_SUBMASK;
	const char *bad = NULL;
	char buf[160];
	if (major != SF_FORMAT_WAV && major != SF_FORMAT_WAVEX && major != SF_FORMAT_RF64) {
		bad = "not a WAV file (visemed reads WAV only)";
	} else if (w->info.channels != 1) {
		snprintf(buf, sizeof buf, "%d channels; visemed needs mono audio (e.g. sox IN -c 1 OUT)",
			 w->info.channels);
		bad = buf;
	} else if (sub != SF_FORMAT_PCM_16 && sub != SF_FORMAT_FLOAT) {
		snprintf(buf, sizeof buf, "unsupported encoding %s; use 16-bit PCM or 32-bit float",
			 subtype_name(sub));
		bad = buf;
	} else if (w->info.samplerate < 8000 || w->info.samplerate > 48000) {
		snprintf(buf, sizeof buf, "sample rate %d Hz is outside 8000-48000 Hz",
			 w->info.samplerate);
		bad = buf;
	} else if (w->info.frames <= 0) {
		bad = "no audio (zero samples)";
	}
	if (bad) {
		snprintf(why, why_len, "%s", bad);
		sf_close(w->f);
		free(w);
		return -EINVAL;
	}
	*out = w;
	return 0;
}

double vm_wav_rate_hz(const struct vm_wav *w)
{
	return w->info.samplerate;
}

uint64_t vm_wav_frames(const struct vm_wav *w)
{
	return (uint64_t)w->info.frames;
}

size_t vm_wav_read(struct vm_wav *w, float *x, size_t n)
{
	sf_count_t k = sf_read_float(w->f, x, (sf_count_t)n);
	return k > 0 ? (size_t)k : 0;
}

void vm_wav_close(struct vm_wav *w)
{
	if (!w)
		return;
	sf_close(w->f);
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
