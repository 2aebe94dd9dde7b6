#!/bin/bash
# Fixed-seed smc-render runs over every scene, estimator and learning mode: each run's summary
# lines and the md5 of its PFM go to OUTDIR/summary.txt. Two binaries' summaries, compared
# without their timing lines, show whether a change kept the images bit for bit
# (docs/results.md, "The vertex distribution: before and after").
# usage: bench/fixed_seed_renders.sh SMC_RENDER OUTDIR
set -euo pipefail
B=$1; O=$2; mkdir -p $O; : > $O/summary.txt
i=0
while read -r args; do
  [ -z "$args" ] && continue
  i=$((i+1))
  echo "== $i: $args" >> $O/summary.txt
  T=2; [[ $args == *immediate* ]] && T=1
  $B $args --seed 7 --threads $T --quiet --output $O/$i.pfm >> $O/summary.txt 2>&1
  md5sum < $O/$i.pfm >> $O/summary.txt
done <<'LIST'
--scene testbed --width 24 --height 24 --spp 8
--scene testbed --width 24 --height 24 --spp 8 --estimator free-flight
--scene testbed --width 24 --height 24 --spp 8 --estimator ray-march
--scene testbed --width 24 --height 24 --spp 8 --anisotropy 0.6
--scene testbed --width 24 --height 24 --spp 8 --anisotropy 0.6 --estimator free-flight
--scene testbed --width 24 --height 24 --spp 8 --anisotropy 0.3 --strategy is1_cv0
--scene testbed --width 24 --height 24 --spp 8 --anisotropy 0.6 --strategy is0_cv2
--scene testbed --width 24 --height 24 --spp 8 --strategy is1_cv1 --phase-aware
--scene testbed --width 16 --height 16 --spp 4 --learning immediate
--scene testbed --width 16 --height 16 --spp 4 --learning immediate --anisotropy 0.6
--scene testbed --width 24 --height 24 --spp 8 --splitting efficiency
--scene two-lights --width 24 --height 24 --spp 8
--scene two-lights --width 24 --height 24 --spp 8 --nee
--scene two-lights --width 24 --height 24 --spp 8 --nee --estimator free-flight --anisotropy 0.5
--scene window --width 24 --height 24 --spp 8
--scene window --width 24 --height 24 --spp 8 --nee
--scene cloud --width 24 --height 24 --spp 4
--scene halfspace --width 16 --height 16 --spp 4
--scene halfspace --width 16 --height 16 --spp 4 --albedo 0.99 --anisotropy 0.85
--scene testbed --width 24 --height 24 --spp 8 --strategy mc
--scene two-lights --width 24 --height 24 --spp 8 --estimator bdpt
--scene cloud --width 16 --height 16 --spp 2 --estimator bdpt
--scene testbed --width 48 --height 48 --spp 32 --anisotropy 0.6
--scene testbed --width 48 --height 48 --spp 32
--scene two-lights --width 48 --height 48 --spp 32 --nee
--scene window --width 48 --height 48 --spp 32 --nee --anisotropy 0.4
LIST
