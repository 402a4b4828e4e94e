# One change to a node of the global scene graph (paper, section 4).

uint8 ADD=0                       # a new node
uint8 UPDATE=1                    # an existing node got new observations (box, points, scores); label kept
uint8 REPLACE=2                   # an existing node's label changed (the class vote was overturned)
uint8 REMOVE=3                    # a node was removed (e.g. merged into another)

uint8 op
ObjectNode node                   # the node after the operation
string previous_label             # REPLACE: the label before; empty otherwise
