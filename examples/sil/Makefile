# The C example of the SIL wire protocol v1 (twin_sil.h): `make` builds smc_client.
# Needs only a C99 compiler and the C library (POSIX sockets, libm).  -std=c99 is ISO C:
# GCC then contracts no multiply-add into an FMA (-ffp-contract=off), which the bit-for-bit
# agreement with the in-process smc relies on (smc_client.c, tests/test_sil_c.py).
CC ?= cc
CFLAGS ?= -O2 -std=c99 -Wall -Wextra
LDLIBS ?= -lm

smc_client: smc_client.c twin_sil.h
	$(CC) $(CFLAGS) -o $@ smc_client.c $(LDLIBS)

clean:
	rm -f smc_client

.PHONY: clean
