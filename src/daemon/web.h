/* visemed — the preview page's files (web/ and the JavaScript client of
 * clients/js/), compiled into the program by scripts/embed.py and served at
 * GET / by server.c.  Nothing here touches a socket. */
#ifndef VM_DAEMON_WEB_H
#define VM_DAEMON_WEB_H

#include <stddef.h>

struct vm_web_file {
	const char *path; /* as requested: "/", "/preview.js", ... */
	const char *type; /* its Content-Type */
	const char *body; /* the bytes, NUL-terminated (text files only) */
	size_t len;
};

/* The file served at `path` (the URL's path, without its query), or NULL. */
const struct vm_web_file *vm_web_find(const char *path);

/* The Content-Security-Policy of the page, its WebSocket connections
 * limited to `host` (the request's Host header; NULL or one with characters
 * a host never has: 'self' alone).  Writes at most cap bytes into buf and
 * returns buf. */
const char *vm_web_csp(const char *host, char *buf, size_t cap);

#endif
