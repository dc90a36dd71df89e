"""Published per-case scores to compare a design against (cases 1..9, in order).

``PAPER_*``: the seed paper's 12th-order data-driven controller, read from the pgfplots tables of its
last figure ("fig:maxycp3sigmayc", shared/paper/data-driven-dsa-hdd.tex). ``EXAMPLE_*``: the benchmark's
example controllers C_dv, C_dp, from shared/benchmark/SPEC.md section 9 (independent re-simulation, four
digits), used when metrics.json carries no "example" block.
"""

from __future__ import annotations

PAPER_MAX_ABS_YCP_NM = (
    26.7650283106618, 25.6457836828652, 25.9119141163557, 27.887167404703, 26.8320481623992,
    27.0423812373186, 25.630673761021, 24.4465518326117, 24.7748680121751,
)
PAPER_THREE_SIGMA_PCT = (
    17.6082646278462, 17.6547703171586, 18.2849688179229, 17.3114323341864, 17.3459362585362,
    17.939147125464, 17.9420770987013, 17.9996699743295, 18.6684711140404,
)
# the paper's text: worst 3 sigma(y_c) "18.8 % of the track width" (its figure's maximum is 18.67)
PAPER_WORST_THREE_SIGMA_PCT_TEXT = 18.8

EXAMPLE_THREE_SIGMA_PCT = (13.5129, 13.1778, 14.0817, 13.1743, 12.8077, 13.6652, 13.8844, 13.5882, 14.5436)
EXAMPLE_MAX_ABS_YCP_NM = (14.312, 13.709, 14.308, 14.547, 13.760, 14.422, 14.121, 13.623, 14.132)
