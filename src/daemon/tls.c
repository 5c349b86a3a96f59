/* visemed — checking a certificate and key with OpenSSL (see tls.h). */
#include <errno.h>
#include <stdio.h>
#include <string.h>

#include <openssl/err.h>
#include <openssl/ssl.h>

#include "tls.h"

/* Whether the file opens at all: an error that says "No such file" or
 * "Permission denied" rather than OpenSSL's. */
static int readable(const char *path, const char *what, char *why, size_t why_len)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		int e = errno;
		snprintf(why, why_len, "tls.%s %s: %s", what, path, strerror(e));
		return -e;
	}
	fclose(f);
	return 0;
}

static int ssl_fail(const char *what, const char *path, char *why, size_t why_len)
{
	char err[200];
	ERR_error_string_n(ERR_get_error(), err, sizeof err);
	ERR_clear_error();
	snprintf(why, why_len, "tls.%s %s: %s", what, path, err);
	return -EINVAL;
}

int vm_tls_check(const char *cert, const char *key, char *why, size_t why_len)
{
	int e;
	if ((e = readable(cert, "cert", why, why_len)) < 0 ||
	    (e = readable(key, "key", why, why_len)) < 0)
		return e;
	SSL_CTX *ctx = SSL_CTX_new(TLS_server_method());
	if (!ctx) {
		snprintf(why, why_len, "tls: OpenSSL cannot make a context (out of memory?)");
		return -ENOMEM;
	}
	ERR_clear_error();
	if (SSL_CTX_use_certificate_chain_file(ctx, cert) != 1)
		e = ssl_fail("cert", cert, why, why_len);
	else if (SSL_CTX_use_PrivateKey_file(ctx, key, SSL_FILETYPE_PEM) != 1)
		e = ssl_fail("key", key, why, why_len);
	else if (SSL_CTX_check_private_key(ctx) != 1)
		e = ssl_fail("key", key, why, why_len);
	SSL_CTX_free(ctx);
	return e;
}
