# Source this (bash) to use the workspace without a ROS install: sets the ROS environment that
# `source ros2_ws/install/setup.bash` would set, pointing at the pinned wheels in .venv/.
_rlt_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_rlt_ws="$_rlt_root/ros2_ws/install"
export AMENT_PREFIX_PATH="$_rlt_ws:$_rlt_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_rlt_ws:$_rlt_root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export PYTHONPATH="$_rlt_ws/lib/python3.11/site-packages${PYTHONPATH:+:$PYTHONPATH}"
export LD_LIBRARY_PATH="$_rlt_ws/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export PATH="$_rlt_root/.venv/bin:$PATH"
# OpenSeesPy's wheel bundles the BLAS/LAPACK/gfortran it links against; last on the path, so a system
# libblas3/liblapack3 (Debian) is preferred where installed.
_rlt_osp="$_rlt_root/.venv/lib/python3.11/site-packages/openseespylinux/lib"
if [ -d "$_rlt_osp" ]; then
  case ":${LD_LIBRARY_PATH:-}:" in *":$_rlt_osp:"*) ;; *) export LD_LIBRARY_PATH="${LD_LIBRARY_PATH:+$LD_LIBRARY_PATH:}$_rlt_osp" ;; esac
fi
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Keep DDS traffic on this host unless the user chose otherwise (multi-host graphs set it to SUBNET).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RLT_ROOT="$_rlt_root"
unset _rlt_root _rlt_ws _rlt_osp
