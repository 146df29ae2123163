#pragma once
#define MPIC_VERSION_STRING "0.1.0"
