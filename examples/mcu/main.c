/* A minimal bare-metal loop around the exported controller (paper_ctrl.h, paper_ctrl.c; see
 * README.md): a 10 kHz timer interrupt reads the sensors, calls paper_ctrl_step and writes the
 * actuators. The hardware access is stubbed (read_sensors, write_actuators, timer_start): replace
 * them with your board's ADC/encoder reads, PWM/DAC writes and timer set-up (CMSIS: SysTick_Config).
 * Nothing here allocates; the controller's whole state is the static `ctrl`. */
#include "paper_ctrl.h"

static paper_ctrl_state ctrl;
static volatile unsigned last_status;   /* for a debugger or a telemetry task */
static volatile unsigned long missing_samples;

/* ---- board stubs ---------------------------------------------------------------------------- */
static void read_sensors(paper_ctrl_real y[PAPER_CTRL_NM]) {
  /* x1, x2, x3 [m]: a failed read may be reported as NaN (0.0f / 0.0f): the step then uses the
   * observer's prediction and flags PAPER_CTRL_MEASUREMENT_MISSING */
  int i;
  for (i = 0; i < PAPER_CTRL_NM; ++i) y[i] = 0.0f;
}
static void write_actuators(const paper_ctrl_real u[PAPER_CTRL_NU]) { (void)u; /* forces u1, u2 [N] */ }
static void timer_start(unsigned hz) { (void)hz; /* e.g. SysTick_Config(SystemCoreClock / hz) */ }

/* ---- the sampled loop ----------------------------------------------------------------------- */
/* The timer interrupt (the name of the vector in a CMSIS start-up file): one controller sample. */
void SysTick_Handler(void);
void SysTick_Handler(void) {
  paper_ctrl_real y[PAPER_CTRL_NM], u[PAPER_CTRL_NU];
  read_sensors(y);
  last_status = paper_ctrl_step(&ctrl, y, u);
  if (last_status & PAPER_CTRL_MEASUREMENT_MISSING) ++missing_samples;
  write_actuators(u);
}

int main(void) {
  paper_ctrl_real y0[PAPER_CTRL_NM];
  paper_ctrl_init(&ctrl);
  read_sensors(y0);
  paper_ctrl_reset(&ctrl, y0);          /* observers at rest at the first measurement */
  timer_start((unsigned)(1.0 / PAPER_CTRL_SAMPLE_TIME + 0.5));
  for (;;) {
    /* background work; a tracking loop writes ctrl.reference[] here (masked interrupts) */
  }
}
