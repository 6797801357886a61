# fast with the SGM back over its full-resolution step's five offsets (P1 0.4, P2 4, lower across image edges:
# the penalties the step had at 3/8 until the seventh session). Since the eighth session that SGM runs on the
# offsets' planes as they are (lrcr_ros/model/sgm.py, sgm_aggregate_planes: about 8 ms at 640x480, where it took
# 18). Measured on the 2-core AVX2 EPYC, int8 (docs/research.md, "2026-12-22 (14)"): realdev 7.99 against fast's
# 8.15 (in-sample; KITTI 2.22, Middlebury 9.05, Scene Flow 25.40 against 25.30), Motorcycle bad-2 10.86 % against
# 11.17 % (held out). 640x480 benchmark medians on a quiet host: 277-309 ms in six runs, then with the faster ZNCC
# 278 / 353 / 287 ms against fast's 275 / 291 / 285 ms in the same three runs (docs/benchmark.md): at or over the
# edge of fast's 0.3 s budget, which is why fast leaves the SGM off.
extends: fast
name: fast_sgm
description: "fast with SGM over the full-resolution step's offsets (better, about 10 ms slower)"
postprocess: {full_res_p1: 0.4, full_res_p2: 4.0}
