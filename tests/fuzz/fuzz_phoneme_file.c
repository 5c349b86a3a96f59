/* visemed — fuzzing the phoneme-file readers (src/cli/phoneme_file.h): JSON
 * lines and Praat TextGrids, as `visemed render` reads them.
 *
 * The readers take a path, so each input is written to a file in $TMPDIR
 * (a tmpfs makes that cheap); the reader then reads it to the end, rewinds
 * and reads it again, and must give the same items both times, each with
 * a terminated symbol and a line number, and a reason with every error. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "phoneme_file.h"

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static char path[4096];

static void cleanup(void)
{
	unlink(path);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
	(void)argc;
	(void)argv;
	const char *dir = getenv("TMPDIR");
	snprintf(path, sizeof path, "%s/visemed-fuzz-phonemes.%ld", dir && *dir ? dir : "/tmp",
		 (long)getpid());
	atexit(cleanup);
	return 0;
}

#define MAX_ITEMS 4096

static int read_all(struct vm_phoneme_file *f, double *starts, int *count)
{
	struct vm_phoneme_item it;
	char why[256];
	int r;
	*count = 0;
	for (;;) {
		why[0] = '\0';
		r = vm_phoneme_file_next(f, &it, why, sizeof why);
		if (r != 1)
			break;
		if (memchr(it.symbol, '\0', sizeof it.symbol) == NULL || it.line < 0)
			abort();
		if (*count < MAX_ITEMS)
			starts[*count] = it.start_s;
		++*count;
	}
	if (r < 0 && !why[0]) {
		fprintf(stderr, "fuzz: an error without a reason\n");
		abort();
	}
	return r;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	FILE *out = fopen(path, "wb");
	if (!out || fwrite(data, 1, size, out) != size || fclose(out))
		abort();
	struct vm_phoneme_file *f;
	char why[256] = "";
	if (vm_phoneme_file_open(path, &f, why, sizeof why) < 0) {
		if (!why[0]) {
			fprintf(stderr, "fuzz: open failed without a reason\n");
			abort();
		}
		return 0;
	}
	static double a[MAX_ITEMS], b[MAX_ITEMS];
	int na, nb;
	int ra = read_all(f, a, &na);
	if (vm_phoneme_file_rewind(f) == 0) {
		int rb = read_all(f, b, &nb);
		int n = na < MAX_ITEMS ? na : MAX_ITEMS;
		if (ra != rb || na != nb || memcmp(a, b, (size_t)n * sizeof *a)) {
			fprintf(stderr, "fuzz: a second reading differs\n");
			abort();
		}
	}
	vm_phoneme_file_close(f);
	return 0;
}
