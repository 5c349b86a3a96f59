/* visemed — JSON configuration helpers (internal; cJSON stays out of the
 * public headers). */
#ifndef VISEMED_CONFIG_H
#define VISEMED_CONFIG_H

#include <stddef.h>

#include <cjson/cJSON.h>

#include "visemed/model.h"

/* Reads a whole file (at most 16 MiB) into a NUL-terminated buffer the
 * caller frees.  NULL with a reason that names the path. */
char *vm_config_read_file(const char *path, size_t *len, char *why, size_t why_len);

/* Parses JSON with // and block comments.  NULL with a reason. */
cJSON *vm_config_parse_json(const char *text, size_t len, char *why, size_t why_len);

/* Builds a model from parsed JSON (the model object itself). */
struct vm_model *vm_model_from_json(const cJSON *root, char *why, size_t why_len);

#endif
