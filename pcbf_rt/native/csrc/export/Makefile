# An exported pcbf_rt safety filter (docs/export.md).
#
#   make DAQP_DIR=<dir>     libpcbf_filter.a, libdaqp.a and the replay program
#   ./replay > trajectory.csv
#
# DAQP_DIR is DAQP's C sources: the root of the daqp source distribution (the folder holding
# csrc/, e.g. `pip download daqp==<version> --no-binary :all: --no-deps`, unpacked) or that
# csrc/ folder itself. DAQP_LIB=<path> links a libdaqp.a built before (`make libdaqp.a`)
# instead of compiling DAQP again; DAQP_DIR still gives its headers.

CC ?= cc
AR ?= ar
CFLAGS ?= -O2
# The filter's code: C99, and no a*b + c fused into fma (its sums must round as the Python
# engine's; blas.c states its fused products itself).
PCBF_CFLAGS = -std=c99 -ffp-contract=off -D_POSIX_C_SOURCE=199309L -Wall -Wextra
# CasADi's generated code has parameters it does not use.
GEN_CFLAGS = $(PCBF_CFLAGS) -Wno-unused-parameter
# DAQP compiled as the daqp Python package compiles it (its setup.py's flags after Python's
# own -fwrapv -O3 -DNDEBUG), so that it rounds alike: without -fwrapv the compiler vectorises
# DAQP's sums differently under -fassociative-math (measured: a last-bit difference in u
# after 614 steps of acc_sudden_stop).
DAQP_CFLAGS = -fwrapv -O3 -DNDEBUG -DPROFILING -fassociative-math -fno-signed-zeros \
              -fno-trapping-math -D_POSIX_C_SOURCE=199309L

DAQP_DIR ?=
DAQP_CSRC := $(if $(wildcard $(DAQP_DIR)/csrc/src/api.c),$(DAQP_DIR)/csrc,$(DAQP_DIR))
DAQP_SRC := $(wildcard $(DAQP_CSRC)/src/*.c)
DAQP_OBJ := $(patsubst $(DAQP_CSRC)/src/%.c,daqp/%.o,$(DAQP_SRC))
DAQP_LIB ?= libdaqp.a
DAQP_INC = -I$(DAQP_CSRC)/include

RUNTIME = runtime.c pcbf.h linalg.c eig.c lmi.c sampled.c guard.c solve.c step.c state.c \
          blas.c blas_gemv.c workspace.c fallback.c filter.c

.PHONY: all clean check-daqp
all: libpcbf_filter.a replay

check-daqp:
	@test -f "$(DAQP_CSRC)/include/api.h" || { echo "make: set DAQP_DIR to DAQP's C \
	sources (the daqp source distribution, or its csrc/ folder); see docs/export.md" >&2; \
	exit 2; }

daqp/%.o: $(DAQP_CSRC)/src/%.c | check-daqp
	@mkdir -p daqp
	$(CC) $(DAQP_CFLAGS) $(DAQP_INC) -c $< -o $@

libdaqp.a: $(DAQP_OBJ) | check-daqp
	$(AR) rcs $@ $(DAQP_OBJ)

pcbf_filter.o: pcbf_filter.c pcbf_filter.h $(RUNTIME) | check-daqp
	$(CC) $(CFLAGS) $(PCBF_CFLAGS) -I. $(DAQP_INC) -c pcbf_filter.c -o $@

model.o: model.c
	$(CC) $(CFLAGS) $(GEN_CFLAGS) -c model.c -o $@

scenario.o: scenario.c scenario.h
	$(CC) $(CFLAGS) $(GEN_CFLAGS) -c scenario.c -o $@

replay.o: replay.c pcbf_filter.h scenario.h
	$(CC) $(CFLAGS) $(PCBF_CFLAGS) -c replay.c -o $@

libpcbf_filter.a: pcbf_filter.o model.o
	$(AR) rcs $@ pcbf_filter.o model.o

replay: replay.o scenario.o libpcbf_filter.a $(DAQP_LIB)
	$(CC) $(CFLAGS) -o $@ replay.o scenario.o libpcbf_filter.a $(DAQP_LIB) -lm

# The replay counting every malloc/calloc/realloc after init (docs/export.md, tests).
replay_counted: replay.c malloc_count.c scenario.o libpcbf_filter.a $(DAQP_LIB)
	$(CC) $(CFLAGS) $(PCBF_CFLAGS) -DPCBF_COUNT_MALLOC -o $@ replay.c malloc_count.c \
	scenario.o libpcbf_filter.a $(DAQP_LIB) -lm \
	-Wl,--wrap=malloc -Wl,--wrap=calloc -Wl,--wrap=realloc

clean:
	rm -rf daqp *.o *.a replay replay_counted
