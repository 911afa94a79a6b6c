# Message with all currently detected persons
#

Header          header       # Header containing timestamp etc. of this message
DetectedPerson[]  detections   # All persons that are currently being detected
