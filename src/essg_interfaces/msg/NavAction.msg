# One action of the paper's action space: 9 moves x 3 rotations (27 actions).
# The move is made first, relative to the current heading, then the rotation.
# stay + no rotation is the stop action.

uint8 STAY=0
uint8 FORWARD=1
uint8 FORWARD_LEFT=2
uint8 LEFT=3
uint8 BACK_LEFT=4
uint8 BACK=5
uint8 BACK_RIGHT=6
uint8 RIGHT=7
uint8 FORWARD_RIGHT=8

int8 ROTATE_RIGHT=-1              # clockwise seen from above, by 90 degrees (yaw decreases)
int8 NO_ROTATION=0
int8 ROTATE_LEFT=1                # counter-clockwise, by 90 degrees (yaw increases, REP 103)

std_msgs/Header header
uint32 episode                    # the episode and step of the frame this action answers
uint32 step
uint8 move                        # one of STAY..FORWARD_RIGHT
int8 rotate                       # one of ROTATE_RIGHT, NO_ROTATION, ROTATE_LEFT
bool stop                         # true exactly when move == STAY and rotate == NO_ROTATION
string policy                     # name of the policy that chose it ("ours", "random", ...)
