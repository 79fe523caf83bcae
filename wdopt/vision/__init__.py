"""Vision pipelines of the three seed machines and the image operations they share.

``build_pipeline(rig)`` returns the pipeline a rig's ``[vision]`` section names (one of
``PIPELINES``); each pipeline's ``process(frame_bgr)`` returns a :class:`FrameResult` of
:class:`Plant` detections, mapped to the ground through the shared camera model
(:class:`GroundMapper`). ``ops`` holds the shared OpenCV steps (colour index, threshold, plant
mask); ``evaluate`` scores a crop/weed separation against labelled masks. ``synthetic`` renders
frames with known plants for tests and benchmarks (imported on its own, not re-exported).
``separators`` maps a crop/weed separator's name (a rig's ``[vision] separator``) to a function
frame -> class mask (0 soil, 1 weed, 2 crop).
"""

from wdopt.vision import ops as ops
from wdopt.vision import separators as separators
from wdopt.vision.evaluate import SeparationScores as SeparationScores
from wdopt.vision.evaluate import carrotweed_names as carrotweed_names
from wdopt.vision.evaluate import evaluate_carrotweed as evaluate_carrotweed
from wdopt.vision.evaluate import score_separation as score_separation
from wdopt.vision.frame import FrameResult as FrameResult
from wdopt.vision.frame import GroundMapper as GroundMapper
from wdopt.vision.frame import Plant as Plant
from wdopt.vision.frame import pixel_ground_grid as pixel_ground_grid
from wdopt.vision.frame import scaled_camera as scaled_camera
from wdopt.vision.li2015 import Li2015Options as Li2015Options
from wdopt.vision.li2015 import Li2015Pipeline as Li2015Pipeline
from wdopt.vision.ops import FrameError as FrameError
from wdopt.vision.ops import check_frame as check_frame
from wdopt.vision.ops import colour_index as colour_index
from wdopt.vision.ops import plant_mask as plant_mask
from wdopt.vision.ops import threshold_value as threshold_value
from wdopt.vision.pipelines import PIPELINES as PIPELINES
from wdopt.vision.pipelines import Pipeline as Pipeline
from wdopt.vision.pipelines import build_pipeline as build_pipeline
from wdopt.vision.xiong2017 import HsvColourModel as HsvColourModel
from wdopt.vision.xiong2017 import ShapeRule as ShapeRule
from wdopt.vision.xiong2017 import Xiong2017Options as Xiong2017Options
from wdopt.vision.xiong2017 import Xiong2017Pipeline as Xiong2017Pipeline
from wdopt.vision.xiong2017 import XiongMasks as XiongMasks
from wdopt.vision.xiong2017 import fit_shape_rule as fit_shape_rule
from wdopt.vision.xiong2017 import train_hsv_from_mask as train_hsv_from_mask
from wdopt.vision.xiong2017 import train_hsv_from_points as train_hsv_from_points
from wdopt.vision.zhang2025 import DistanceTrigger as DistanceTrigger
from wdopt.vision.zhang2025 import Zhang2025Options as Zhang2025Options
from wdopt.vision.zhang2025 import Zhang2025Pipeline as Zhang2025Pipeline
