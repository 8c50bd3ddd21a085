#!/usr/bin/env bash
# AUTO-07p's demo bvp and examples/auto_bvp.py side by side (benchmarks/anchor_auto_bvp.py).
#
# usage: anchor_auto_bvp.sh AUTO_SRC [REPEATS]
#   AUTO_SRC  an AUTO-07p source tree (public repository auto-07p/auto-07p); from a bare git
#             directory D:  mkdir -p SRC && git --git-dir=D archive HEAD | tar -x -C SRC
#             Measured 2026-12-15 with commit 44cc1c4 (set ABVP_AUTO_COMMIT to record it).
#   REPEATS   timed repeats (default 7; medians reported)
# env: ABVP_WORK (scratch, default a new temporary directory); ABVP_REUSE_AUTO=1 skips the
#      AUTO rebuild if $ABVP_WORK/auto07p/lib/bvp.o exists; PYTHON (default the shared venv).
# AUTO is copied to $ABVP_WORK/auto07p and built there (configure --disable-plaut --disable-plaut04;
# serial make; gfortran needed). demos/bvp/bvp.f90 is compiled as is (bvp.exe) and, with analytic
# derivatives added for JAC=1, as bvpjac.exe, with AUTO's cmds.make flags (-g -fopenmp -O).
# The only file written outside $ABVP_WORK is anchor_auto_bvp.py's result, build/bench/auto_bvp.json
# (or $ELASTOBIF_BENCH_DIR).
set -euo pipefail
SRC=$(cd "${1:?usage: anchor_auto_bvp.sh AUTO_SRC [REPEATS]}" && pwd)
REPEATS=${2:-7}
HERE=$(cd "$(dirname "$0")" && pwd)
W=${ABVP_WORK:-$(mktemp -d)}
PY=${PYTHON:-/work/main/.venv/bin/python}
mkdir -p "$W"
command -v gfortran >/dev/null || { echo "gfortran missing: apt-get update && apt-get install -y gfortran" >&2; exit 1; }

if [ "${ABVP_REUSE_AUTO:-0}" != 1 ] || [ ! -f "$W/auto07p/lib/bvp.o" ]; then
  rm -rf "$W/auto07p" && mkdir -p "$W/auto07p"
  (cd "$SRC" && tar -c --exclude=.git .) | tar -x -C "$W/auto07p"
  (cd "$W/auto07p" && ./configure --disable-plaut --disable-plaut04 > "$W/configure.log" 2>&1 && make > "$W/make.log" 2>&1)
fi
test -f "$W/auto07p/lib/bvp.o" || { echo "AUTO build failed, see $W/make.log" >&2; exit 1; }

mkdir -p "$W/exe"
cp "$W/auto07p/demos/bvp/bvp.f90" "$W/exe/bvp.f90"
cat > "$W/exe/bvpjac.f90" <<'F90EOF'
!---------------------------------------------------------------------- 
!---------------------------------------------------------------------- 
!   bvp :    A nonlinear ODE eigenvalue problem
!   (copy of AUTO-07p demos/bvp/bvp.f90 with analytic derivatives added for JAC=1)
!---------------------------------------------------------------------- 
!---------------------------------------------------------------------- 

SUBROUTINE FUNC(NDIM,U,ICP,PAR,IJAC,F,DFDU,DFDP) 
!--------- ---- 

  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM, IJAC, ICP(*)
  DOUBLE PRECISION, INTENT(IN) :: U(NDIM), PAR(*)
  DOUBLE PRECISION, INTENT(OUT) :: F(NDIM)
  DOUBLE PRECISION, INTENT(INOUT) :: DFDU(NDIM,*), DFDP(NDIM,*)

  DOUBLE PRECISION pi

  pi = 4.d0*ATAN(1.d0)

  F(1) = U(2)
  F(2) = -( PAR(1)*pi )**2 * U(1) + U(1)**2

  IF(IJAC.EQ.0)RETURN
  DFDU(1,1) = 0.d0
  DFDU(1,2) = 1.d0
  DFDU(2,1) = -( PAR(1)*pi )**2 + 2.d0*U(1)
  DFDU(2,2) = 0.d0
  IF(IJAC.EQ.1)RETURN
  DFDP(1:2,1:2) = 0.d0
  DFDP(2,1) = -2.d0*PAR(1)*pi**2 * U(1)

END SUBROUTINE FUNC

SUBROUTINE STPNT(NDIM,U,PAR,T) 
!--------- ----- 

  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM
  DOUBLE PRECISION, INTENT(INOUT) :: U(NDIM), PAR(*)
  DOUBLE PRECISION, INTENT(IN) :: T

  PAR(1:2) = 0.0d0

  U = 0.0d0

END SUBROUTINE STPNT

SUBROUTINE BCND(NDIM,PAR,ICP,NBC,U0,U1,FB,IJAC,DBC) 
!--------- ---- 

  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM, ICP(*), NBC, IJAC
  DOUBLE PRECISION, INTENT(IN) :: PAR(*), U0(NDIM), U1(NDIM)
  DOUBLE PRECISION, INTENT(OUT) :: FB(NBC)
  DOUBLE PRECISION, INTENT(INOUT) :: DBC(NBC,*)

  FB = (/ U0(1), U1(1) /)

  IF(IJAC.EQ.0)RETURN
  DBC(1:NBC,1:2*NDIM) = 0.d0
  DBC(1,1) = 1.d0
  DBC(2,NDIM+1) = 1.d0
  IF(IJAC.EQ.1)RETURN
  DBC(1:NBC,2*NDIM+1:2*NDIM+2) = 0.d0

END SUBROUTINE BCND

SUBROUTINE ICND(NDIM,PAR,ICP,NINT,U,UOLD,UDOT,UPOLD,FI,IJAC,DINT)
!--------- ----

  IMPLICIT NONE
  INTEGER, INTENT(IN) :: NDIM, ICP(*), NINT, IJAC
  DOUBLE PRECISION, INTENT(IN) :: PAR(*)
  DOUBLE PRECISION, INTENT(IN) :: U(NDIM), UOLD(NDIM), UDOT(NDIM), UPOLD(NDIM)
  DOUBLE PRECISION, INTENT(OUT) :: FI(NINT)
  DOUBLE PRECISION, INTENT(INOUT) :: DINT(NINT,*)

  FI = (/ U(1)-PAR(2) /)

  IF(IJAC.EQ.0)RETURN
  DINT(1,1) = 1.d0
  DINT(1,2) = 0.d0
  IF(IJAC.EQ.1)RETURN
  DINT(1,NDIM+1) = 0.d0
  DINT(1,NDIM+2) = -1.d0

END SUBROUTINE ICND

SUBROUTINE FOPT 
END SUBROUTINE FOPT

SUBROUTINE PVLS
END SUBROUTINE PVLS
F90EOF
for e in bvp bvpjac; do
  (cd "$W/exe" && gfortran -g -fopenmp -O -c $e.f90 -o $e.o && gfortran -g -fopenmp -O $e.o -o $e.exe "$W"/auto07p/lib/*.o)
done

echo "machine: nproc $(nproc), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2-); loadavg $(cut -d' ' -f1-3 /proc/loadavg)"
rm -rf "$W/runs"
cd "$HERE/.."
ABVP_AUTO_COMMIT=${ABVP_AUTO_COMMIT:-$(git -C "$SRC" rev-parse --short HEAD 2>/dev/null || echo unknown)} \
OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" \
  "$PY" "$HERE/anchor_auto_bvp.py" "$W/exe" "$W/runs" "$REPEATS"
