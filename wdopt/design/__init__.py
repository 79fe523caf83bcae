"""Design tools: derived rig quantities (report), figures and the demo job."""
