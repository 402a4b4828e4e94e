# One change to an edge of the global scene graph (paper, section 4).

uint8 ADD=0                       # a new edge between two nodes
uint8 UPDATE=1                    # the edge was observed again with the same predicate (score updated)
uint8 REPLACE=2                   # the edge's predicate changed
uint8 REMOVE=3                    # the edge was removed (one of its nodes was removed)

uint8 op
Relation relation                 # the edge after the operation
string previous_predicate         # REPLACE: the predicate before; empty otherwise
