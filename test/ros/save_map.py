#!/usr/bin/python3
"""Calls NODE/save_map (std_srvs/Trigger); prints the reply, exit 1 on failure.
Debian ships no Python module for std_srvs: the service type is made here
(Trigger: an empty request; the reply `bool success`, `string message`)."""
import sys

import genpy.dynamic
import rospy

node = sys.argv[1] if len(sys.argv) > 1 else "/feeler_node"
classes = genpy.dynamic.generate_dynamic("std_srvs/TriggerResponse",
                                         "bool success\nstring message\n")
Response = classes["std_srvs/TriggerResponse"]
Request = genpy.dynamic.generate_dynamic("std_srvs/TriggerRequest", "")["std_srvs/TriggerRequest"]


class Trigger:
    _type = "std_srvs/Trigger"
    _md5sum = "937c9679a518e3a18d831e57125ea522"  # std_srvs/Trigger.h
    _request_class = Request
    _response_class = Response


rospy.wait_for_service(node + "/save_map", timeout=10)
reply = rospy.ServiceProxy(node + "/save_map", Trigger)(Request())
print(f"save_map: success {reply.success}, {reply.message}")
sys.exit(0 if reply.success else 1)
