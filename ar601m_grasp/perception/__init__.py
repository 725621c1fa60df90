"""Perception: handles in a point cloud (after ten Pas and Platt's handle_detector, ISER 2014).

The public API: ``detect_handles(points_base, config, *, rng=None, timings=None,
viewpoint=None)`` returns ``Handle`` values, best first (viewpoint: the camera's position in
base_link, for the depth noise and the silhouette; the config's head camera if None);
``HandleDetectorConfig`` holds every threshold; ``sensor`` the Kinect's noise model. Test
clouds come from the experiment harness's synthetic Kinect (``experiments.synthetic``). No
rclpy in here.
"""

from ar601m_grasp.perception.boxes import BoxFit, fit_upright_box
from ar601m_grasp.perception.cloud import voxel_downsample, workspace_mask
from ar601m_grasp.perception.config import HandleDetectorConfig, parameter_descriptions
from ar601m_grasp.perception.detector import detect_handles
from ar601m_grasp.perception.handles import Handle, canonical_axis, fit_cylinder
from ar601m_grasp.perception.quadric import fit_quadrics_taubin, surface_patches
from ar601m_grasp.perception.shells import ShellArray, fit_circles_taubin
from ar601m_grasp.perception.table import TablePlane, cluster_points, fit_table_plane

__all__ = [
    'BoxFit',
    'Handle',
    'HandleDetectorConfig',
    'ShellArray',
    'TablePlane',
    'canonical_axis',
    'cluster_points',
    'detect_handles',
    'fit_circles_taubin',
    'fit_cylinder',
    'fit_quadrics_taubin',
    'fit_table_plane',
    'fit_upright_box',
    'parameter_descriptions',
    'surface_patches',
    'voxel_downsample',
    'workspace_mask',
]
