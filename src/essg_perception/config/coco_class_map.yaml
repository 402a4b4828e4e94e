# Class map for a torchvision Mask R-CNN trained on COCO (the 91-index COCO_V1 categories), e.g. the
# maskrcnn_resnet50_fpn COCO weights a robot user downloads elsewhere and copies to the robot:
#   perception --ros-args -p detector:=torchvision -p detector_weights:=/path/maskrcnn_resnet50_fpn_coco.pth \
#              -p detector_class_map:=<share>/essg_perception/config/coco_class_map.yaml
# Model class index -> our label (essg_graph.labels); COCO classes not listed are dropped.
architecture: maskrcnn_resnet50_fpn
num_classes: 91
min_size: 480          # the model's own resize; torchvision's default 800 is slow on a CPU
max_size: 640
mask_threshold: 0.5
classes:
  37: BasketBall       # sports ball
  39: BaseballBat
  43: TennisRacket
  44: Bottle
  46: WineBottle       # wine glass: the closest of our classes
  47: Cup
  48: Fork
  49: Knife
  50: Spoon
  51: Bowl
  53: Apple
  62: Chair
  63: Sofa             # couch
  64: HousePlant       # potted plant
  65: Bed
  67: DiningTable
  70: Toilet
  72: Television       # tv
  73: Laptop
  75: RemoteControl
  77: CellPhone
  78: Microwave
  80: Toaster
  81: Sink
  82: Fridge           # refrigerator
  84: Book
  85: AlarmClock       # clock
  86: Vase
  88: TeddyBear
