"""The paper's three synthetic data sets (ROS-free): scenes, true costs, demonstrations, files."""

from .dataset import Dataset, DatasetError, load_dataset, save_dataset, split_scenes
from .demonstrations import DemoParams
from .generate import generate_dataset
from .occupancy import FREE, HEADING, OCCUPIED, UNKNOWN
from .scenes import KINDS, make_scene, Scene, SceneParams
from .true_cost import CostParams

__all__ = [
    'CostParams', 'Dataset', 'DatasetError', 'DemoParams', 'FREE', 'HEADING', 'KINDS',
    'OCCUPIED', 'Scene', 'SceneParams', 'UNKNOWN', 'generate_dataset', 'load_dataset',
    'make_scene', 'save_dataset', 'split_scenes',
]
