#!/usr/bin/env bash
# Make here what benchmarks/gpu_session.sh carries to the device machine (once per checkout; both are ignored):
#   .whl      cp312 wheels of what the device image lacks (mujoco, mujoco-mjx, ompl, trimesh, pycollada, ...)
#   .gpuwork  an MPNet-sized s2d model (parameters only: the optimizer state would not fit the carry limit)
#             and its native data, so the planner stage skips its build (about 2 minutes on a 2-core CPU)
#
#   bash benchmarks/gpu_prepare.sh            # then: device run `bash benchmarks/gpu_session.sh all`,
#                                             #       carry [".whl", ".gpuwork"]
set -eu
cd "$(dirname "$0")/.."
PY=${PYTHON:-$( [ -x .venv/bin/python ] && echo .venv/bin/python || echo python3 )}
for d in /.whl/ /.gpuwork/; do
  grep -qx "$d" .git/info/exclude 2>/dev/null || echo "$d" >> .git/info/exclude
done
mkdir -p .whl
"$PY" -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
  --platform manylinux2014_x86_64 --platform any -d .whl \
  mujoco==4.0.1 mujoco-core==4.0.1 mujoco-mjx==3.17.0 ompl==2.0.1 trimesh==5.2.5 pycollada==0.9.3 \
  networkx==3.7 etils==1.15.0 glfw==2.11.1 pyopengl==4.0.0 python-dateutil==4.0.0
if [ ! -d .gpuwork/ckpt ]; then
  rm -rf .gpuwork && mkdir -p .gpuwork
  "$PY" benchmarks/gpu_planner.py --stage build --work .gpuwork
  last=$(ls .gpuwork/ckpt/checkpoints | sort -n | tail -1)
  for s in .gpuwork/ckpt/checkpoints/*; do [ "$(basename "$s")" = "$last" ] || rm -rf "$s"; done
  rm -rf ".gpuwork/ckpt/checkpoints/$last/train"
fi
du -sh .whl .gpuwork
