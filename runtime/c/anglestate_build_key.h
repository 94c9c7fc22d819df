/* The key a shared build of anglestate's C was made for: runtime/cbuild.py compiles this
 * file with -DANGLESTATE_BUILD_KEY="<hex>" (a hash of the sources, the compiler and the
 * flags) and checks it when it loads the library. */
#ifndef ANGLESTATE_BUILD_KEY_H
#define ANGLESTATE_BUILD_KEY_H

#ifdef __cplusplus
extern "C" {
#endif

const char *anglestate_build_key(void);

#ifdef __cplusplus
}
#endif

#endif /* ANGLESTATE_BUILD_KEY_H */
