/* Mohamed 2005's collocated hub PD as a client of `flexlink serve` (docs/protocol.md).
 *
 * The law of scenarios/seed004_single_link_pd_chain.toml's hub_pd, computed as
 * flexlink/controllers/pid.py computes it (the same floating-point operations in the same
 * order, so a lockstep run reproduces `flexlink run` bit for bit):
 *   e = r(t) - theta,  r(t) = 0.785398... for t >= 0 (the 45 deg step)
 *   u = K_p e + K_i (I + e dt) - K_d theta_dot,  K_p = 2, K_i = 0, K_d = 0.06 [N m per rad, N m s per rad]
 * limited to the drive's command range from the header with conditional integration (pid's
 * output_limit). Serve it with
 *   flexlink serve scenarios/seed004_single_link_pd_chain.toml --replace hub_pd \
 *       --set controllers.hub_pd.output_limit=0.156
 * (the limit only makes `flexlink run`'s recorded command the clamped one the client must send).
 *
 * Build: make remote-client.  Run: examples/remote/pd_client PORT [HOST]  (HOST: 127.0.0.1)
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#define MAX_FRAME (1u << 20)

static const double KP = 2.0, KI = 0.0, KD = 0.06, AMPLITUDE = 0.7853981633974483, T0 = 0.0;

/* little-endian fields, whatever the host's byte order */
static uint64_t get_u(const unsigned char *p, int bytes) {
    uint64_t v = 0;
    for (int i = bytes - 1; i >= 0; i--) v = (v << 8) | p[i];
    return v;
}
static double get_f64(const unsigned char *p) {
    uint64_t v = get_u(p, 8);
    double d;
    memcpy(&d, &v, 8);
    return d;
}
static void put_u(unsigned char *p, uint64_t v, int bytes) {
    for (int i = 0; i < bytes; i++, v >>= 8) p[i] = (unsigned char)(v & 0xff);
}
static void put_f64(unsigned char *p, double d) {
    uint64_t v;
    memcpy(&v, &d, 8);
    put_u(p, v, 8);
}

static int read_all(int fd, unsigned char *buf, size_t n) {
    while (n > 0) {
        ssize_t got = read(fd, buf, n);
        if (got <= 0) return -1;
        buf += got;
        n -= (size_t)got;
    }
    return 0;
}
static int write_all(int fd, const unsigned char *buf, size_t n) {
    while (n > 0) {
        ssize_t put = write(fd, buf, n);
        if (put <= 0) return -1;
        buf += put;
        n -= (size_t)put;
    }
    return 0;
}

/* one frame into buf: its type byte, then the payload; returns the payload's length or -1 */
static long read_frame(int fd, unsigned char *buf) {
    unsigned char head[4];
    if (read_all(fd, head, 4) < 0) return -1;
    uint32_t n = (uint32_t)get_u(head, 4);
    if (n < 1 || n > MAX_FRAME || read_all(fd, buf, n) < 0) return -1;
    return (long)n - 1;
}

static int find(char **names, uint32_t n, const char *name) {
    for (uint32_t i = 0; i < n; i++)
        if (strcmp(names[i], name) == 0) return (int)i;
    fprintf(stderr, "pd_client: the server offers no %s\n", name);
    exit(2);
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: pd_client PORT [HOST]\n");
        return 2;
    }
    const char *host = argc > 2 ? argv[2] : "127.0.0.1";
    struct addrinfo hints = {0}, *addr;
    hints.ai_socktype = SOCK_STREAM;
    if (getaddrinfo(host, argv[1], &hints, &addr) != 0) {
        fprintf(stderr, "pd_client: cannot resolve %s\n", host);
        return 2;
    }
    int fd = socket(addr->ai_family, addr->ai_socktype, addr->ai_protocol);
    if (fd < 0 || connect(fd, addr->ai_addr, addr->ai_addrlen) < 0) {
        fprintf(stderr, "pd_client: cannot connect to %s:%s\n", host, argv[1]);
        return 1;
    }
    freeaddrinfo(addr);
    int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);

    static unsigned char in[MAX_FRAME], out[4 + 1 + 8 + 8 * 4096];
    /* the header: version, counts, rate, dt, duration, command ranges, names */
    long size = read_frame(fd, in);
    if (size < 0 || in[0] != 'H' || size < 36) {
        fprintf(stderr, "pd_client: no header from the server%s%.*s\n", size > 0 && in[0] == 'X' ? ": " : "",
                size > 0 && in[0] == 'X' ? (int)size : 0, (const char *)in + 1);
        return 1;
    }
    const unsigned char *p = in + 1;
    uint32_t version = (uint32_t)get_u(p, 4), n_obs = (uint32_t)get_u(p + 4, 4), n_cmd = (uint32_t)get_u(p + 8, 4);
    double rate = get_f64(p + 12);
    if (version != 1 || n_cmd > 4096) {
        fprintf(stderr, "pd_client: protocol version %u, this client speaks 1\n", version);
        return 1;
    }
    const unsigned char *ranges = p + 36;
    char **names = malloc(sizeof(char *) * (n_obs + n_cmd));
    char *name = (char *)(ranges + 16 * n_cmd), *end = (char *)in + 1 + size;
    for (uint32_t i = 0; i < n_obs + n_cmd; i++) {
        names[i] = name;
        name += strnlen(name, (size_t)(end - name)) + 1;
        if (name > end) {
            fprintf(stderr, "pd_client: malformed header\n");
            return 1;
        }
    }
    int angle = find(names, n_obs, "hub_angle"), rate_in = find(names, n_obs, "hub_rate");
    int drive = find(names + n_obs, n_cmd, "drive");
    double limit = get_f64(ranges + 16 * drive + 8);  /* the drive's upper bound */

    double dt = 1.0 / rate, integral = 0.0;
    for (;;) {
        size = read_frame(fd, in);
        if (size < 0) {
            fprintf(stderr, "pd_client: the server closed the connection\n");
            return 1;
        }
        if (in[0] == 'E') {
            printf("pd_client: %.*s\n", (int)size, (const char *)in + 1);
            return 0;
        }
        if (in[0] == 'X') {
            fprintf(stderr, "pd_client: error from the server: %.*s\n", (int)size, (const char *)in + 1);
            return 1;
        }
        if (in[0] != 'O' || size != 16 + 8 * (long)n_obs) {
            fprintf(stderr, "pd_client: unexpected frame '%c'\n", in[0]);
            return 1;
        }
        uint64_t k = get_u(in + 1, 8);
        double t = get_f64(in + 9);
        double y = get_f64(in + 17 + 8 * angle), y_rate = get_f64(in + 17 + 8 * rate_in);

        double error = (t >= T0 ? AMPLITUDE : 0.0) - y;
        double u = KP * error + KI * (integral + error * dt) - KD * y_rate;
        if (fabs(u) < limit)
            integral += error * dt;
        else
            u = u < -limit ? -limit : (u > limit ? limit : u);

        uint32_t n = 1 + 8 + 8 * n_cmd;
        put_u(out, n, 4);
        out[4] = 'C';
        put_u(out + 5, k, 8);
        for (uint32_t i = 0; i < n_cmd; i++) put_f64(out + 13 + 8 * i, (int)i == drive ? u : 0.0);
        if (write_all(fd, out, 4 + n) < 0) {
            fprintf(stderr, "pd_client: the server closed the connection\n");
            return 1;
        }
    }
}
