/* visemed — the recogniser's settings, the same whichever back end is built
 * (recognise.h), so that a configuration reads alike in every build. */
#include "visemed/recognise.h"

void vm_recogniser_config_init(struct vm_recogniser_config *c, double sample_rate_hz)
{
	if (!c)
		return;
	c->sample_rate_hz = sample_rate_hz;
	c->model_dir = NULL;
	c->phone_lm = NULL;
	/* 98 % of espeak-ng's phonemes are final unchanged (the same as
	 * when the utterance has ended) after 0.21 s at 16 kHz and 0.22 s at
	 * 8, 22.05 and 48 kHz; at 0.2 s 97.3-97.7 % (98 % within 10 ms), at
	 * 0.15 s 90-92 % (bench/bench_recognise.c, 13 utterances, 5 voices).
	 * 0.2 s is the most asked for; a pipeline asks for less (pipeline.c). */
	c->delay_s = 0.2;
}
