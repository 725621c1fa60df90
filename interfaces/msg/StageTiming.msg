# The outcome and wall time of one stage of the grasp pipeline.

# Stage name, e.g. 'detect', 'target', 'fingers', 'plan', 'execute', 'lift'.
string stage
# Wall-clock time the stage took [s].
float64 seconds
# True if the stage succeeded.
bool success
# Human-readable outcome of the stage.
string message
