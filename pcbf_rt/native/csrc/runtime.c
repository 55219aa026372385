/* The native step's runtime as one translation unit (compiled once per pcbf_rt build). */
#include "pcbf.h"
#include "linalg.c"
#include "eig.c"
#include "lmi.c"
#include "sampled.c"
#include "guard.c"
#include "solve.c"
#include "step.c"
