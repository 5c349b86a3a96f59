/* visemed — the certificate and key of wss:// and https:// (the "tls" keys
 * of config/visemed.json).  libwebsockets does the TLS; this checks the
 * files first, because libwebsockets quietly serves without a certificate
 * when the files are missing and cannot say whether a reload worked. */
#ifndef VISEMED_TLS_H
#define VISEMED_TLS_H

#include <stddef.h>

/* Do `cert` (PEM, the chain) and `key` (PEM) load, and does the key belong
 * to the certificate?  Returns 0, or a negative errno with the reason
 * naming the file. */
int vm_tls_check(const char *cert, const char *key, char *why, size_t why_len);

#endif
