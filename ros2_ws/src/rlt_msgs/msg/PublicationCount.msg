# What one node published on each of its topics, announced once when the node ends (after every reliable
# reader has acknowledged its data). The recorder compares these counts with what the bag holds.
std_msgs/Header header      # stamp: wall-clock time of the announcement
string node                 # fully qualified name of the publishing node
string[] topics             # fully qualified topic names
uint64[] counts             # messages published on topics[k]
bool complete               # true when every reliable reader acknowledged every message in time
