/* See anglestate_build_key.h. */
#include "anglestate_build_key.h"

#ifndef ANGLESTATE_BUILD_KEY
#define ANGLESTATE_BUILD_KEY "unkeyed"
#endif

const char *anglestate_build_key(void)
{
    return ANGLESTATE_BUILD_KEY;
}
