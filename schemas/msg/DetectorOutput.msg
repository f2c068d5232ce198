# A slip detector's answer for one window of /sync/samples, recorded live (slipkit record/run
# --detector). header.stamp: the window's last sample's stamp (that /sync/sample's header.stamp).
std_msgs/Header header
uint64 sync_seq                  # seq of the window's last /sync/sample
float32 probability              # the detector's slip probability for the window, in [0, 1]
bool slip                        # after the detection rule: two consecutive outputs >= 0.5
uint64 inference_ns              # the detector's predict time for the batch holding this window
