"""The native step's results, as it writes them after each call (``csrc/pcbf.h``'s ``OUT_*``).

The results sit in the filter's snapshot buffer (:class:`~pcbf_rt.record.RecordSpec`'s
``results``), so the one copy a call makes for its record keeps them too.
"""

(QP_STATUS, ITERATIONS, SOLVES, SOLVE_TIME, GUARD_SCALE, K_OK, SAFE, MARGIN, ROUNDS, MISSED,
 ERR_KIND, ERR_ROW, ERR_VALUE, ERR_FLAG, SHORT_ROW, SHORT_VALUE, COLD_RETRIES, STEP_NS, H,
 SIZE) = range(20)
