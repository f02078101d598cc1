// Every message of the wire contract.
#pragma once

#include "raf/proto/clock.hpp"
#include "raf/proto/command.hpp"
#include "raf/proto/detections.hpp"
#include "raf/proto/mechatag.hpp"
#include "raf/proto/referee.hpp"
