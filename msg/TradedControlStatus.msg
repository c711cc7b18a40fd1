# TradedControlStatus.msg: the traded-control supervisor's state (/traded_control/status)
std_msgs/Header header
string mode                     # early | late
string phase                    # initialising | waiting | demonstrating | planning | executing | recovering | done
uint32 pick                     # index of the current pick, from 0
uint32 picks_total
string object_name              # the decided goal ('' before one)
string direction
string message                  # what happened last, and why, for failures and recoveries
string[] unavailable            # nodes or services that do not answer now
