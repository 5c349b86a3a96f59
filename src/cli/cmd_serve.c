/* visemed serve: the daemon.  visemed devices: the capture inputs. */
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "server.h"
#include "capture.h"

static const char usage[] =
	"usage: visemed serve [OPTIONS]\n"
	"\n"
	"The daemon: WebSocket sessions at ws://ADDRESS:PORT/v1/sessions/{id}\n"
	"(docs/PROTOCOL.md), /healthz, /readyz and /metrics on the same port.\n"
	"SIGTERM stops it within a second; SIGQUIT (or POST /drain) drains it: no\n"
	"new sessions, the running utterances finish, then it exits; SIGHUP\n"
	"re-reads the configuration.\n"
	"\n"
	"options:\n"
	"  --config FILE       settings (config/visemed.json documents every key)\n"
	"  --address A         listen address (default 127.0.0.1)\n"
	"  --port N            listen port (default 7681; 0: any free port)\n"
	"  --port-file FILE    write the port listened on to FILE (for tests)\n"
	"  --model FILE        the model (default: built in)\n"
	"  --capture[=DEVICE]  also capture from a PortAudio input into session\n"
	"                      'mic' (DEVICE: a name from visemed devices)\n"
	"  --vmc [HOST:]PORT   send the capture session's frames over the VMC\n"
	"                      protocol (OSC/UDP, set vrm0) to HOST (default\n"
	"                      127.0.0.1): VSeeFace, VNyan, Warudo listen on 39539\n"
	"  -h, --help          this text\n";

struct overrides {
	const char *address, *model, *port_file, *capture_device;
	int port; /* -1: not given */
	bool capture;
	char vmc_host[256];
	int vmc_port; /* 0: no --vmc */
};

/* --vmc [HOST:]PORT, HOST a name, an IPv4 address or a [bracketed] IPv6
 * one.  0, or -1 after saying what is wrong. */
static int parse_vmc(const char *arg, struct overrides *o)
{
	const char *colon = strrchr(arg, ':'), *port = colon ? colon + 1 : arg;
	snprintf(o->vmc_host, sizeof o->vmc_host, "127.0.0.1");
	if (colon) {
		const char *h = arg;
		size_t n = (size_t)(colon - arg);
		if (n >= 2 && h[0] == '[' && h[n - 1] == ']')
			h++, n -= 2;
		if (n == 0 || n >= sizeof o->vmc_host) {
			vm_cli_error("serve", "--vmc %s: want [HOST:]PORT, e.g. --vmc 39539", arg);
			return -1;
		}
		snprintf(o->vmc_host, sizeof o->vmc_host, "%.*s", (int)n, h);
	}
	if (vm_cli_int("serve", "--vmc", port, &o->vmc_port) < 0)
		return -1;
	if (o->vmc_port < 1 || o->vmc_port > 65535) {
		vm_cli_error("serve", "--vmc %s: the port must be 1-65535 (VMC receivers listen on "
				      "39539)", arg);
		return -1;
	}
	return 0;
}

static void apply(struct vm_server_config *c, void *arg)
{
	const struct overrides *o = arg;
	if (o->address)
		snprintf(c->address, sizeof c->address, "%s", o->address);
	if (o->port >= 0)
		c->port = o->port;
	if (o->model)
		snprintf(c->model_path, sizeof c->model_path, "%s", o->model);
	if (o->port_file)
		snprintf(c->port_file, sizeof c->port_file, "%s", o->port_file);
	if (o->capture) {
		c->capture.enabled = true;
		if (o->capture_device)
			snprintf(c->capture.device, sizeof c->capture.device, "%s",
				 o->capture_device);
	}
	if (o->vmc_port && c->n_sinks < VM_SINK_MAX) {
		struct vm_sink_config *k = &c->sinks[c->n_sinks++];
		memset(k, 0, sizeof *k);
		k->type = VM_SINK_VMC;
		snprintf(k->session, sizeof k->session, "%s", c->capture.session);
		snprintf(k->address, sizeof k->address, "%s", o->vmc_host);
		k->port = o->vmc_port;
		snprintf(k->output, sizeof k->output, "vrm0");
	}
}

int vm_cmd_serve(int argc, char **argv)
{
	static const struct option opts[] = {
		{"config", required_argument, NULL, 'c'},
		{"address", required_argument, NULL, 'a'},
		{"port", required_argument, NULL, 'p'},
		{"port-file", required_argument, NULL, 'P'},
		{"model", required_argument, NULL, 'm'},
		{"capture", optional_argument, NULL, 'C'},
		{"vmc", required_argument, NULL, 'V'},
		{"help", no_argument, NULL, 'h'},
		{NULL, 0, NULL, 0},
	};
	struct overrides o = {.port = -1};
	const char *config = NULL;
	int c;
	optind = 1;
	while ((c = getopt_long(argc, argv, "h", opts, NULL)) != -1) {
		switch (c) {
		case 'c':
			config = optarg;
			break;
		case 'a':
			o.address = optarg;
			break;
		case 'p':
			if (vm_cli_int("serve", "--port", optarg, &o.port) < 0 || o.port < 0 ||
			    o.port > 65535) {
				vm_cli_error("serve", "--port must be 0-65535");
				return 2;
			}
			break;
		case 'P':
			o.port_file = optarg;
			break;
		case 'm':
			o.model = optarg;
			break;
		case 'C':
			o.capture = true;
			o.capture_device = optarg;
			break;
		case 'V':
			if (parse_vmc(optarg, &o) < 0)
				return 2;
			break;
		case 'h':
			return vm_cli_usage(usage, true);
		default:
			return vm_cli_usage(usage, false);
		}
	}
	if (optind != argc) {
		vm_cli_error("serve", "unexpected argument '%s' (see visemed serve --help)",
			     argv[optind]);
		return 2;
	}
	struct vm_server_config cfg;
	vm_server_config_init(&cfg);
	char why[400];
	if (config && vm_server_config_load(config, &cfg, why, sizeof why) < 0) {
		vm_cli_error("serve", "%s", why);
		return 1;
	}
	apply(&cfg, &o);
	int rc = vm_server_run(&cfg, config, apply, &o);
	vm_server_config_destroy(&cfg);
	return rc;
}

int vm_cmd_devices(int argc, char **argv)
{
	if (argc > 1 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
		puts("usage: visemed devices\n\nLists the PortAudio input devices: index, name, "
		     "host API, channels,\ndefault rate; * marks the default input.");
		return 0;
	}
	return vm_capture_list(stdout) < 0 ? 1 : 0;
}
