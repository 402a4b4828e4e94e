# Where an episode of the simulator stands; published by sim_bridge after every reset and step.

uint8 RUNNING=0
uint8 STOPPED=1                   # the policy chose stop
uint8 MAX_STEPS=2                 # the step budget ran out
uint8 FAILED=3                    # reset failed (see message)

std_msgs/Header header
uint32 episode
uint32 step
string scene
uint8 state
bool last_move_blocked            # the last action's move hit an obstacle; the agent stayed
string message
