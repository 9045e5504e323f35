#!/usr/bin/env bash
# Runs every scene the Newton engine's refactor must leave bitwise unchanged, with the binary
# given as $1, into the directory $2 (one run directory a scene). Long scenes are shortened with
# --set; the convex-splitting variants cover each Newton problem and each preconditioner path.
# Usage: results/newton-engine/scenes.sh BINARY OUTDIR [SCENE...]   (then compare.sh OLD NEW)
set -euo pipefail
bin=$1; out=$2; only=" ${*:3} "
mkdir -p "$out"
run() { local name=$1; shift; [ "$only" = "  " ] || [[ "$only" == *" $name "* ]] || return 0; "$bin" run "$@" --out "$out/$name" --force --quiet >"$out/$name.log" 2>&1 || echo "exit $? : $name" >>"$out/$name.log"; }
ck="--set output.checkpoint_every"
# The shipped scenes, shortened.
run validation            configs/validation.toml --set time.t_end=3000 $ck=1000
run validation-explicit   configs/validation-explicit.toml --set time.t_end=20
run validation-wide       configs/validation-wide.toml --set time.t_end=500
run validation-wide-expl  configs/validation-wide-explicit.toml --set time.t_end=5
run validation-3d         configs/validation-3d.toml --set 'domain.particles=[24,24,24]' --set time.t_end=300
run coarsening            configs/coarsening.toml --set time.t_end=500
run coarsening-3d         configs/coarsening-3d.toml --set 'domain.particles=[20,20,20]' --set time.t_end=200
run membrane              configs/membrane.toml --set output.every=2 --set time.t_end=100 $ck=50
run membrane-wide         configs/membrane-wide.toml --set output.every=2 --set time.t_end=30
run membrane-explicit     configs/membrane-explicit.toml --set output.every=2 --set time.t_end=2
run membrane-3d           configs/membrane-3d.toml --set output.every=2 --set 'domain.particles=[16,16,32]' --set 'initial.layers=[{ z_max = 16.0, c0 = 0.4 }, { c0 = 0.01 }]' --set time.t_end=60
run ternary-periodic      configs/ternary-periodic.toml --set time.t_end=300 $ck=100
run nips                  configs/nips.toml --set 'domain.particles=[64,128]' --set 'initial.layers=[{ y_max = 38.0, phi = [0.2, 0.01] }, { phi = [0.006, 0.98] }]' --set time.t_end=1600 --set output.every=160 --set output.vtk_every=800 $ck=800
# Convex splitting, constant mobility: FFT (K⁺, curved update, Jacobi rows in the deep quench)
# and Fourier-banded (fraction to the boundary, line search on Φ').
run cs-fft-0.12           configs/validation.toml --set model.kbt=0.12 --set time.t_end=200 $ck=100
run cs-fft-0.05           configs/validation.toml --set model.kbt=0.05 --set 'domain.particles=[48,48]' --set time.t_end=60
run cs-fft-order1         configs/validation.toml --set model.kbt=0.1 --set time.scheme=convex_splitting --set time.order=1 --set time.adaptive=false --set time.dt=5 --set time.t_end=300
run cs-banded-0.12        configs/membrane.toml --set output.every=2 --set model.kbt=0.12 --set time.t_end=60
run cs-fh                 configs/validation.toml --set model.free_energy=flory_huggins --set model.n1=100 --set model.n2=1 --set model.chi=1.2 --set time.t_end=200
# Convex splitting, degenerate mobility (Newton–GMRES).
run cs-mob-fft            configs/validation.toml --set 'domain.particles=[32,32]' --set model.kbt=0.05 --set 'model.mobility={ kind = "degenerate", m0 = 4.0 }' --set time.t_end=100 $ck=50
run cs-mob-order1         configs/validation.toml --set 'domain.particles=[32,32]' --set model.kbt=0.05 --set 'model.mobility={ kind = "degenerate", m0 = 4.0 }' --set time.scheme=convex_splitting --set time.order=1 --set time.adaptive=false --set time.dt=10 --set time.t_end=300
run cs-mob-banded         configs/membrane.toml --set output.every=2 --set 'domain.particles=[60,80]' --set 'initial.layers=[{ y_max = 40.0, c0 = 0.4 }, { c0 = 0.01 }]' --set model.kbt=0.12 --set 'model.mobility={ kind = "degenerate", m0 = 4.0 }' --set time.t_end=40
# Ternary, a composition mobility without noise, and with noise at order 1.
run ternary-fixed         configs/ternary-periodic.toml --set 'domain.particles=[48,48]' --set time.order=1 --set time.adaptive=false --set time.dt=2 --set time.t_end=200
