# One piece of fence motion of a plan primitive (onejoc_ros.planning.plan.FenceMotion), in plan order.
# The executor rebuilds the streamed fence trajectory from these, so a plan message is complete data.
string KIND_MOVE="move"
string KIND_HOLD="hold"
string kind                             # move: rest to rest to `angle` at up to `speed`; hold: keep the angle
float64 angle                           # rad, target of a move (NaN for a hold)
float64 speed                           # rad/s, speed limit of a move; NaN: the cell's max speed
float64 duration                        # s, holds only
bool carrying                           # the part is stuck to the fence during this move (a stable push)
string label                            # e.g. "push to theta_plus", "drift", "catch", "settle"
float64 acceleration                    # rad/s^2, ramp limit of a move (at most the cell's); NaN: the cell's max
