/* visemed — tokens, roles, session globs and Origins (see auth.h). */
#include <arpa/inet.h>
#include <errno.h>
#include <fnmatch.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "auth.h"
#include "jsonc.h"

#define TOKEN_MAX 256  /* bytes; a hex token of 32 random bytes is 64 */
#define ORIGIN_MAX 256

struct token {
	char *secret;
	size_t len;
	unsigned roles;
	char **sessions; /* fnmatch(3) patterns */
	size_t n_sessions;
	uint64_t principal;
};

struct vm_auth {
	int refs;
	bool required, allow_unauthenticated;
	char *token_file;
	struct token *tokens;
	size_t n_tokens;
	char **origins;
	size_t n_origins;
};

/* FNV-1a, 64 bits, with the top bit set: the same value for every
 * connection of one token, never 0, and apart from the per-connection
 * serials of connections without a token (which stay below 2^63). */
static uint64_t principal_of(const char *s, size_t n)
{
	uint64_t h = 0xcbf29ce484222325ULL;
	for (size_t i = 0; i < n; i++) {
		h ^= (unsigned char)s[i];
		h *= 0x100000001b3ULL;
	}
	return h | (1ULL << 63);
}

/* Equal without an early exit: the time depends on the lengths only. */
static bool same_secret(const char *a, size_t alen, const char *b, size_t blen)
{
	unsigned char diff = alen != blen;
	for (size_t i = 0; i < blen; i++)
		diff |= (unsigned char)(b[i] ^ (i < alen ? a[i] : 0));
	return diff == 0;
}

static void free_token(struct token *t)
{
	if (t->secret)
		memset(t->secret, 0, t->len);
	free(t->secret);
	for (size_t i = 0; i < t->n_sessions; i++)
		free(t->sessions[i]);
	free(t->sessions);
}

struct vm_auth *vm_auth_ref(struct vm_auth *a)
{
	if (a)
		a->refs++;
	return a;
}

void vm_auth_unref(struct vm_auth *a)
{
	if (!a || --a->refs > 0)
		return;
	for (size_t i = 0; i < a->n_tokens; i++)
		free_token(&a->tokens[i]);
	free(a->tokens);
	for (size_t i = 0; i < a->n_origins; i++)
		free(a->origins[i]);
	free(a->origins);
	free(a->token_file);
	free(a);
}

static bool printable_token(const char *s)
{
	for (; *s; s++)
		if (*s <= ' ' || *s > '~')
			return false;
	return true;
}

/* One element of a token list ("where[i]").  Never puts the secret into a
 * message. */
static void parse_token(struct vm_jsonc_ctx *c, const cJSON *j, const char *where, int i,
			struct token *t)
{
	if (!cJSON_IsObject(j)) {
		vm_jsonc_fail(c, "%s[%d]: want an object {\"token\", \"roles\", \"sessions\"}", where,
			      i);
		return;
	}
	const cJSON *s = cJSON_GetObjectItemCaseSensitive(j, "token");
	if (!cJSON_IsString(s) || !s->valuestring[0] || strlen(s->valuestring) > TOKEN_MAX ||
	    !printable_token(s->valuestring)) {
		vm_jsonc_fail(c, "%s[%d].token: want a string of 1-%d printable characters without "
				 "spaces (e.g. from openssl rand -hex 32)",
			      where, i, TOKEN_MAX);
		return;
	}
	t->len = strlen(s->valuestring);
	if (!(t->secret = strdup(s->valuestring))) {
		vm_jsonc_fail(c, "out of memory");
		return;
	}
	t->principal = principal_of(t->secret, t->len);
	const cJSON *roles = cJSON_GetObjectItemCaseSensitive(j, "roles");
	if (!cJSON_IsArray(roles) || !cJSON_GetArraySize(roles)) {
		vm_jsonc_fail(c, "%s[%d].roles: want a list of \"produce\", \"watch\", \"metrics\"",
			      where, i);
		return;
	}
	const cJSON *r;
	cJSON_ArrayForEach(r, roles) {
		const char *name = cJSON_IsString(r) ? r->valuestring : "";
		if (!strcmp(name, "produce"))
			t->roles |= VM_ROLE_PRODUCE;
		else if (!strcmp(name, "watch"))
			t->roles |= VM_ROLE_WATCH;
		else if (!strcmp(name, "metrics"))
			t->roles |= VM_ROLE_METRICS;
		else
			vm_jsonc_fail(c, "%s[%d].roles: want \"produce\", \"watch\" or \"metrics\"",
				      where, i);
	}
	const cJSON *ss = cJSON_GetObjectItemCaseSensitive(j, "sessions");
	if (!ss || cJSON_IsNull(ss)) {
		ss = NULL; /* every session */
	} else if (!cJSON_IsArray(ss)) {
		vm_jsonc_fail(c, "%s[%d].sessions: want a list of session ids or globs (\"npc-*\")",
			      where, i);
		return;
	}
	size_t n = ss ? (size_t)cJSON_GetArraySize(ss) : 1;
	if (!(t->sessions = calloc(n, sizeof *t->sessions))) {
		vm_jsonc_fail(c, "out of memory");
		return;
	}
	if (!ss) {
		t->sessions[0] = strdup("*");
		t->n_sessions = t->sessions[0] ? 1 : 0;
		return;
	}
	const cJSON *p;
	cJSON_ArrayForEach(p, ss) {
		if (!cJSON_IsString(p) || !p->valuestring[0] || strlen(p->valuestring) > 128) {
			vm_jsonc_fail(c, "%s[%d].sessions: want strings of 1-128 characters", where,
				      i);
			return;
		}
		if (!(t->sessions[t->n_sessions] = strdup(p->valuestring))) {
			vm_jsonc_fail(c, "out of memory");
			return;
		}
		t->n_sessions++;
	}
}

/* Appends the tokens of a JSON list to a->tokens. */
static void parse_tokens(struct vm_jsonc_ctx *c, struct vm_auth *a, const cJSON *list,
			 const char *where)
{
	if (!cJSON_IsArray(list)) {
		vm_jsonc_fail(c, "%s: want a list of tokens", where);
		return;
	}
	int n = cJSON_GetArraySize(list);
	struct token *grown = realloc(a->tokens, (a->n_tokens + (size_t)n + 1) * sizeof *grown);
	if (!grown) {
		vm_jsonc_fail(c, "out of memory");
		return;
	}
	a->tokens = grown;
	for (int i = 0; i < n && !c->failed; i++) {
		struct token *t = &a->tokens[a->n_tokens];
		memset(t, 0, sizeof *t);
		a->n_tokens++; /* freed with the rest, complete or not */
		parse_token(c, cJSON_GetArrayItem(list, i), where, i, t);
		for (size_t k = 0; k + 1 < a->n_tokens && !c->failed; k++)
			if (same_secret(t->secret, t->len, a->tokens[k].secret, a->tokens[k].len))
				vm_jsonc_fail(c, "%s[%d].token: the same token twice (give one token "
						 "all its roles)",
					      where, i);
	}
}

static int load_token_file(struct vm_auth *a, char *why, size_t why_len)
{
	char *text, inner[256];
	size_t len;
	int e = vm_jsonc_read_file(a->token_file, &text, &len, why, why_len);
	if (e < 0)
		return e;
	cJSON *root;
	e = vm_jsonc_parse(text, len, &root, inner, sizeof inner);
	memset(text, 0, len); /* the file holds secrets */
	free(text);
	if (e < 0) {
		snprintf(why, why_len, "%s: %s", a->token_file, inner);
		return e;
	}
	struct vm_jsonc_ctx c = {.why = inner, .why_len = sizeof inner};
	parse_tokens(&c, a, root, "tokens");
	cJSON_Delete(root);
	if (c.failed) {
		snprintf(why, why_len, "%s: %s", a->token_file, inner);
		return -EINVAL;
	}
	return 0;
}

static void parse_origins(struct vm_jsonc_ctx *c, struct vm_auth *a, const cJSON *list)
{
	if (!list || cJSON_IsNull(list))
		return;
	if (!cJSON_IsArray(list)) {
		vm_jsonc_fail(c, "allowed_origins: want a list of \"scheme://host[:port]\"");
		return;
	}
	if (!(a->origins = calloc((size_t)cJSON_GetArraySize(list) + 1, sizeof *a->origins))) {
		vm_jsonc_fail(c, "out of memory");
		return;
	}
	const cJSON *o;
	cJSON_ArrayForEach(o, list) {
		const char *s = cJSON_IsString(o) ? o->valuestring : "";
		const char *host = strstr(s, "://");
		if (!host || host == s || !host[3] || strchr(host + 3, '/') ||
		    strlen(s) > ORIGIN_MAX) {
			vm_jsonc_fail(c, "allowed_origins: want \"scheme://host[:port]\" without a "
					 "path, as browsers send it (\"https://example.org\")");
			return;
		}
		if (!(a->origins[a->n_origins] = strdup(s))) {
			vm_jsonc_fail(c, "out of memory");
			return;
		}
		a->n_origins++;
	}
}

int vm_auth_load(const cJSON *auth, const cJSON *origins, struct vm_auth **out, char *why,
		 size_t why_len)
{
	char inner[256];
	struct vm_jsonc_ctx c = {.why = inner, .why_len = sizeof inner};
	struct vm_auth *a = calloc(1, sizeof *a);
	if (!a) {
		snprintf(why, why_len, "out of memory");
		return -ENOMEM;
	}
	a->refs = 1;
	if (auth && !cJSON_IsNull(auth) && !cJSON_IsObject(auth))
		vm_jsonc_fail(&c, "auth: want an object {\"tokens\", \"token_file\"}");
	const cJSON *tokens = cJSON_GetObjectItemCaseSensitive(auth, "tokens");
	if (tokens && !cJSON_IsNull(tokens))
		parse_tokens(&c, a, tokens, "auth.tokens");
	char file[1024] = "";
	vm_jsonc_string(&c, auth, "token_file", "auth", file, sizeof file);
	const cJSON *au = cJSON_GetObjectItemCaseSensitive(auth, "allow_unauthenticated");
	if (au && !cJSON_IsBool(au))
		vm_jsonc_fail(&c, "auth.allow_unauthenticated: want true or false");
	a->allow_unauthenticated = cJSON_IsTrue(au);
	parse_origins(&c, a, origins);
	if (c.failed) {
		snprintf(why, why_len, "%s", inner);
		vm_auth_unref(a);
		return -EINVAL;
	}
	if (file[0]) {
		int e = (a->token_file = strdup(file)) ? load_token_file(a, why, why_len) : -ENOMEM;
		if (e < 0) {
			if (e == -ENOMEM && !a->token_file)
				snprintf(why, why_len, "out of memory");
			vm_auth_unref(a);
			return e;
		}
	}
	a->required = a->n_tokens > 0 || a->token_file;
	*out = a;
	return 0;
}

bool vm_auth_required(const struct vm_auth *a)
{
	return a && a->required;
}

bool vm_auth_allow_unauthenticated(const struct vm_auth *a)
{
	return a && a->allow_unauthenticated;
}

size_t vm_auth_token_count(const struct vm_auth *a)
{
	return a ? a->n_tokens : 0;
}

const char *vm_auth_token_file(const struct vm_auth *a)
{
	return a ? a->token_file : NULL;
}

int vm_auth_check(const struct vm_auth *a, const char *authorization, const char *query_token,
		  struct vm_grant *g)
{
	*g = (struct vm_grant){.roles = VM_ROLES_ALL, .token = -1};
	if (!vm_auth_required(a))
		return 0;
	const char *presented = query_token;
	if (authorization) {
		/* RFC 6750 2.1: the scheme is case-insensitive */
		if (strncasecmp(authorization, "Bearer ", 7))
			return -EACCES;
		presented = authorization + 7;
		while (*presented == ' ')
			presented++;
	}
	if (!presented || !*presented)
		return -EACCES;
	size_t len = strlen(presented);
	int found = -1;
	for (size_t i = 0; i < a->n_tokens; i++) /* all of them, whichever matches */
		if (same_secret(presented, len, a->tokens[i].secret, a->tokens[i].len))
			found = (int)i;
	if (found < 0)
		return -EACCES;
	*g = (struct vm_grant){.roles = a->tokens[found].roles,
			       .authenticated = true,
			       .principal = a->tokens[found].principal,
			       .token = found};
	return 0;
}

bool vm_auth_principal_known(const struct vm_auth *a, uint64_t principal)
{
	for (size_t i = 0; a && i < a->n_tokens; i++)
		if (a->tokens[i].principal == principal)
			return true;
	return false;
}

bool vm_auth_session_allowed(const struct vm_auth *a, const struct vm_grant *g,
			     const char *session_id)
{
	if (!g->authenticated)
		return true;
	if (!a || g->token < 0 || (size_t)g->token >= a->n_tokens)
		return false;
	const struct token *t = &a->tokens[g->token];
	for (size_t i = 0; i < t->n_sessions; i++)
		if (fnmatch(t->sessions[i], session_id, 0) == 0)
			return true;
	return false;
}

/* origin == scheme "://" host */
static bool same_origin(const char *origin, const char *scheme, const char *host)
{
	size_t n = strlen(scheme);
	return !strncmp(origin, scheme, n) && !strncmp(origin + n, "://", 3) &&
	       !strcmp(origin + n + 3, host);
}

bool vm_auth_origin_allowed(const struct vm_auth *a, const char *origin, const char *host)
{
	if (!origin)
		return true;
	if (host && host[0] &&
	    (same_origin(origin, "http", host) || same_origin(origin, "https", host)))
		return true;
	for (size_t i = 0; a && i < a->n_origins; i++)
		if (!strcmp(origin, a->origins[i]))
			return true;
	return false;
}

bool vm_auth_address_is_loopback(const char *address)
{
	unsigned char b[16];
	if (!strcasecmp(address, "localhost"))
		return true;
	if (inet_pton(AF_INET, address, b) == 1)
		return b[0] == 127;
	if (inet_pton(AF_INET6, address, b) == 1) {
		static const unsigned char loop6[16] = {[15] = 1};
		return !memcmp(b, loop6, sizeof loop6);
	}
	return false;
}
